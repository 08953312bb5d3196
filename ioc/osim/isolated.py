"""OpenSim runs in a process of its own, never in the toolkit's.

OpenSim 4.6's wheel ships its own libcasadi.so.3.7 (for Moco), and the casadi 3.8 wheel's
module needs a library of the same name: whichever is imported second fails to load, and once
OpenSim is imported it puts its folder on LD_LIBRARY_PATH, which breaks casadi in every child
process too (Dask workers included). So every call that needs OpenSim goes through `call`,
which runs it in one spawned helper process kept for the life of this one.
"""

from __future__ import annotations

import atexit
import importlib.util
import multiprocessing
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from ioc.osim import INSTALL_HINT, OpenSimMissingError

_pool: ProcessPoolExecutor | None = None
_in_helper = False


def opensim_available() -> bool:
    """Whether OpenSim's Python package is installed (found without importing it)."""
    try:
        return importlib.util.find_spec("opensim") is not None
    except ValueError:  # a module set to None in sys.modules: treated as absent
        return False


def check_available() -> None:
    """Raise an error that says how to install OpenSim when it is missing."""
    if not opensim_available():
        raise OpenSimMissingError(f"OpenSim's Python package is not installed; install it with {INSTALL_HINT}")


def _mark_helper() -> None:
    global _in_helper
    _in_helper = True


def call(function: Callable[..., Any], *args: Any) -> Any:
    """function(*args) in the OpenSim helper process (a module-level function and picklable arguments)."""
    if _in_helper:
        return function(*args)
    check_available()
    global _pool
    if _pool is None:
        _pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"), initializer=_mark_helper)
        atexit.register(_pool.shutdown)
    return _pool.submit(function, *args).result()
