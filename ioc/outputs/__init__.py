"""What the toolkit writes: CSV tables and figures of references, simulations and fits."""
