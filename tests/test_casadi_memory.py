"""The CasADi NLP's memory: its estimate with the library's criteria, and a Dask worker's room."""

from __future__ import annotations

import pytest

import forward.casadi.memory as memory


def test_the_angular_momentum_doubles_the_estimate() -> None:
    paper = memory.nlp_memory_gb(137)
    library = memory.nlp_memory_gb(137, ("joint_acceleration", "angular_momentum", "knee_strike_extension"))
    assert paper == pytest.approx(0.5 + 0.045 * 137)
    assert library - paper == pytest.approx(0.055 * 137)


def test_the_refusal_names_the_criterion_that_needs_the_memory(monkeypatch) -> None:
    monkeypatch.setattr(memory, "available_memory_gb", lambda: 12.0)
    memory.check_memory(137)  # 6.7 GB
    with pytest.raises(memory.NlpTooLarge, match=r"137 knots with angular_momentum needs about 14\.2 GB .* 12\.0 GB"):
        memory.check_memory(137, ("angular_momentum", "effort_strength"))


def test_a_dask_worker_has_the_room_under_its_restart_threshold() -> None:
    """A Dask nanny restarts its worker at 95 % of its memory limit: an NLP must fit under that, not the machine."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, memory_limit="2GiB",
                      dashboard_address=None) as cluster, Client(cluster) as client:
        inside = client.submit(memory.available_memory_gb, pure=False).result()
    assert 0.0 < inside < 0.95 * 2.0  # what the worker process already holds is taken off
    assert memory.available_memory_gb() > 2.0  # outside a worker: the machine's
