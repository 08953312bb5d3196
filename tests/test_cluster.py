"""Batch commands on Dask distributed: a real scheduler and real workers on loopback, a worker killed mid-run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ioc.study.references import reference_summary
from ioc.study.parallel import map_tasks

DASK = str(Path(sys.executable).parent / "dask")
TIMINGS = ("ik_ms_per_frame",)


def _results(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in TIMINGS}


@pytest.fixture
def scheduler(tmp_path):
    """A `dask scheduler` on 127.0.0.1 (random port) and a way to start `dask worker`s on it."""
    address_file = tmp_path / "scheduler.json"
    processes = [subprocess.Popen([DASK, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                   "--scheduler-file", str(address_file)],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    for _ in range(300):
        if address_file.exists() and address_file.stat().st_size:
            break
        time.sleep(0.1)
    address = json.loads(address_file.read_text())["address"]

    def start_worker(name: str) -> subprocess.Popen:
        # No nanny: the killed process is the worker itself, not a child its nanny would restart.
        worker = subprocess.Popen([DASK, "worker", address, "--nthreads", "1", "--no-nanny", "--no-dashboard",
                                   "--name", name], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                  env={**os.environ, "OMP_NUM_THREADS": "1"})
        processes.append(worker)
        return worker

    yield address, start_worker
    for process in reversed(processes):
        process.kill()
        process.wait()


def _wait_for_workers(address: str, n: int) -> None:
    from distributed import Client

    with Client(address, timeout=30) as client:
        client.wait_for_workers(n, timeout=60)


def test_a_worker_killed_mid_run_loses_no_result(scheduler, tmp_path, monkeypatch) -> None:
    address, start_worker = scheduler
    monkeypatch.setenv("IOC_CACHE_DIR", str(tmp_path / "cache"))  # the workers inherit it
    doomed = start_worker("doomed")
    start_worker("survivor")
    _wait_for_workers(address, 2)
    tasks = [(s, "normal") for s in ("s01", "s02", "s03", "s04")]
    killer = subprocess.Popen([sys.executable, "-c", f"import os, time; time.sleep(4); os.kill({doomed.pid}, 9)"])
    results = map_tasks(reference_summary, tasks, scheduler=address, use_cache=False)
    killer.wait()
    assert doomed.poll() == -signal.SIGKILL  # it died while the tasks ran (each takes several seconds)
    serial = [reference_summary(s, t, use_cache=False) for s, t in tasks]
    assert [_results(r) for r in results] == [_results(r) for r in serial]
    assert [(r["subject"], r["trial"]) for r in results] == tasks


def test_a_local_cluster_gives_the_serial_results_in_task_order() -> None:
    tasks = [("s03", "fast"), ("s02", "normal")]
    results = map_tasks(reference_summary, tasks, workers=2, use_cache=True)
    assert [_results(r) for r in results] == [_results(reference_summary(s, t, use_cache=True)) for s, t in tasks]


def test_a_trial_that_fails_is_reported_and_the_others_go_on(tmp_path, monkeypatch) -> None:
    import shutil

    from ioc.paths import data_dir

    data = tmp_path / "data"
    shutil.copytree(data_dir(), data)
    damaged = next((data / "schreiber2019" / "c3d" / "2014004").glob("*_C4_*.c3d"))  # s02's normal walk
    damaged.write_bytes(damaged.read_bytes()[:1184])
    monkeypatch.setenv("IOC_DATA_DIR", str(data))
    res = subprocess.run([sys.executable, "-m", "ioc", "reference", "--cohort", "paper9", "--trial", "normal",
                          "--workers", "2", "--json"], capture_output=True, text=True, timeout=600,
                         env={**os.environ, "IOC_CACHE_DIR": str(tmp_path / "cache")})
    assert res.returncode == 2 and "Traceback" not in res.stderr
    summaries = json.loads(res.stdout)
    assert [s["subject"] for s in summaries] == [f"s0{k}" for k in range(1, 10)]
    failed = [s for s in summaries if "error" in s]
    assert [s["subject"] for s in failed] == ["s02"] and "damaged" in failed[0]["error"]


def _dies_on_s02(subject: str) -> dict:
    if subject == "s02":
        os._exit(1)  # as a worker the kernel kills for its memory, or a crash in a solver, leaves
    return {"subject": subject}


def test_a_task_that_kills_its_workers_is_its_row_and_the_others_go_on() -> None:
    import dask

    from ioc.errors import IocError

    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):  # one death is the last
        rows = map_tasks(_dies_on_s02, [("s01",), ("s02",), ("s03",)], workers=2,
                         on_killed=lambda task, why: {"subject": task[0], "error": why})
        assert [r["subject"] for r in rows] == ["s01", "s02", "s03"]
        assert "error" not in rows[0] and "error" not in rows[2]
        assert rows[1]["error"].startswith("s02: every Dask worker that ran it died")
        with pytest.raises(IocError, match="s02: every Dask worker that ran it died .* run it alone"):
            map_tasks(_dies_on_s02, [("s02",)], workers=1)


def test_an_unreachable_scheduler_is_a_clear_error() -> None:
    res = subprocess.run([sys.executable, "-m", "ioc", "reference", "--cohort", "paper9",
                          "--scheduler", "tcp://127.0.0.1:9"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "no Dask scheduler answers at tcp://127.0.0.1:9" in res.stderr
    assert "Traceback" not in res.stderr


def test_an_interrupted_cohort_reruns_only_its_missing_tasks(tmp_path) -> None:
    cache = tmp_path / "cache"
    env = {**os.environ, "IOC_CACHE_DIR": str(cache)}
    entries = cache / "reference"
    # Two tasks finished before, by single-subject runs: the interruption then never races a task.
    for subject in ("s01", "s02"):
        subprocess.run([sys.executable, "-m", "ioc", "reference", "--subject", subject], capture_output=True,
                       text=True, timeout=300, env=env, check=True)
    done = {p.name: p.stat().st_mtime_ns for p in entries.glob("*.npz")}
    assert len(done) == 2, done
    command = [sys.executable, "-m", "ioc", "reference", "--cohort", "paper9", "--workers", "2", "--json"]
    first = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    # Ctrl-C once the cluster is up and the tasks are about to be submitted: its progress bar's 0/9.
    seen = ""
    while not seen.endswith("0/9") and first.poll() is None:
        seen += first.stderr.read(1)
    first.send_signal(signal.SIGINT)
    _, err = first.communicate(timeout=120)
    assert first.returncode == 130 and "Traceback" not in seen + err, seen + err
    interrupted = {p.name: p.stat().st_mtime_ns for p in entries.glob("*.npz")}
    assert len(interrupted) < 9 and {name: interrupted[name] for name in done} == done, interrupted
    rerun = subprocess.run(command, capture_output=True, text=True, timeout=600, env=env)
    assert rerun.returncode == 0, rerun.stderr
    after = {p.name: p.stat().st_mtime_ns for p in entries.glob("*.npz")}
    assert len(after) == 9 and {name: after[name] for name in interrupted} == interrupted  # none was redone
    assert [s["subject"] for s in json.loads(rerun.stdout)] == [f"s0{k}" for k in range(1, 10)]
