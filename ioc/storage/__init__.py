"""Storing results: atomic writes of files and folders, and the cache of references, solutions and fits."""
