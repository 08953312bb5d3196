"""Inverse optimal control of human walking: fit gait cost weights to motion capture.

Kept free of heavy imports so that the `ioc` command line starts fast.
"""
