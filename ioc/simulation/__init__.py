"""A subject's forward problem: its phase plan, the cached FDDP/IPOPT solves, the evaluation against the MoCap."""
