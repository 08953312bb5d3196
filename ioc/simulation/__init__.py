"""A subject's forward problem: its phase plan, the cached FDDP/IPOPT solves, the evaluation against the MoCap."""

# The knot lengths a gait plan is built for (s): beyond 50 ms a heel-contact phase has a knot or two.
DT_RANGE_S = (0.0, 0.05)
