"""The inverse problems: a demonstration to explain, its reconstruction, the KKT-residual and bilevel fits."""
