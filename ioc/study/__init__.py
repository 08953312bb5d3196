"""Studies built on the estimators: a subject's fit, Table I over a cohort, the synthetic check, benchmarks."""
