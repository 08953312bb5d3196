"""Shared test setup: keep every test's cache writes out of the user's ~/.cache; s02's model and plan."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(scope="session", autouse=True)
def _isolated_cache_dir(tmp_path_factory: pytest.TempPathFactory):
    """Point IOC_CACHE_DIR at a session temp dir (inherited by subprocesses too)."""
    previous = os.environ.get("IOC_CACHE_DIR")
    os.environ["IOC_CACHE_DIR"] = str(tmp_path_factory.mktemp("ioc-cache"))
    yield
    if previous is None:
        os.environ.pop("IOC_CACHE_DIR", None)
    else:
        os.environ["IOC_CACHE_DIR"] = previous


@pytest.fixture(scope="session")
def s02():
    """s02's scaled model and the phase plan of its normal trial (10 ms knots)."""
    from ioc.simulation.gait_plan import plan_from_reference
    from ioc.mocap.pipeline import build_reference

    reference = build_reference("s02", "normal")
    return reference.model(), plan_from_reference(reference)
