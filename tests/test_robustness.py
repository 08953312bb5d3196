"""Nothing hangs, nothing is lost: bad numbers, unwritable outputs, a damaged cache, Ctrl-C, a busy machine."""

from __future__ import annotations

import json
import os
import re
import pty
import signal
import subprocess
import sys
import time

import pytest

from ioc.storage.atomic import write_directory, write_file
from ioc.storage.cache import STALE_PARTIAL_S, write_json

# Fields of a reference summary that are timings, not results.
TIMINGS = ("ik_ms_per_frame",)


def _ioc(*args: str, env: dict | None = None, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "ioc", *args], capture_output=True, text=True, timeout=timeout,
                          check=False, env={**os.environ, **(env or {})})


def _results(stdout: str) -> dict:
    summary = json.loads(stdout)
    return {k: v for k, v in summary.items() if k not in TIMINGS}


@pytest.mark.parametrize(("args", "message"), [
    (("--dt", "0"), "argument --dt: 0 is out of range: give a number in (0, 0.05] s"),
    (("--dt", "-0.01"), "argument --dt: -0.01 is out of range"),
    (("--dt", "inf"), "argument --dt: inf is out of range"),
    (("--max-iterations", "-5"), "argument --max-iterations: -5 is out of range: give an integer >= 1"),
    (("--max-iterations", "0"), "argument --max-iterations: 0 is out of range"),
    (("--max-iterations", "ten"), "'ten' is not an integer"),
])
def test_numeric_options_out_of_range_exit_2_with_the_allowed_range(args, message) -> None:
    res = _ioc("simulate", "--subject", "s02", *args)
    assert res.returncode == 2 and message in res.stderr and "Traceback" not in res.stderr


@pytest.mark.parametrize("args", [("fit", "--subject", "s07", "--workers", "0"),
                                  ("report", "--workers", "-1"),
                                  ("fit", "--subject", "s07", "--max-solves", "0"),
                                  ("dev", "validate-synthetic", "--seed", "-1")])
def test_counts_below_their_minimum_exit_2(args) -> None:
    res = _ioc(*args)
    assert res.returncode == 2 and "is out of range" in res.stderr and "Traceback" not in res.stderr


def test_the_library_refuses_a_knot_length_the_solver_would_change() -> None:
    from ioc.assets import load_weights
    from ioc.errors import IocError
    from ioc.simulation.simulate import build_simulation

    with pytest.raises(IocError, match="knot length -0.01 s is out of range"):
        build_simulation("s02", "normal", load_weights("paper"), dt_s=-0.01)
    with pytest.raises(IocError, match="iteration budget 0 is out of range"):
        build_simulation("s02", "normal", load_weights("paper"), max_iterations=0)


@pytest.mark.parametrize("layout", ["file", "under a file"])
def test_an_out_that_cannot_be_a_folder_is_refused_before_any_work(tmp_path, layout) -> None:
    existing = tmp_path / "results.csv"
    existing.write_text("keep me")
    out = existing if layout == "file" else existing / "s02"
    cache = tmp_path / "cache"
    res = _ioc("reference", "--subject", "s02", "--out", str(out), env={"IOC_CACHE_DIR": str(cache)})
    assert res.returncode == 2 and f"--out {out}" in res.stderr and "Traceback" not in res.stderr
    assert "building the reference" not in res.stderr and not (cache / "reference").exists()  # nothing computed
    assert existing.read_text() == "keep me"


def test_an_unwritable_cache_still_gives_the_result_with_a_warning(tmp_path) -> None:
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("")
    res = _ioc("reference", "--subject", "s02", "--json", env={"IOC_CACHE_DIR": str(blocker / "cache")})
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["subject"] == "s02"
    assert "warning: the cache folder" in res.stderr and "set IOC_CACHE_DIR" in res.stderr
    assert "Traceback" not in res.stderr


def test_a_damaged_cache_entry_is_named_removed_and_recomputed_to_the_same_result(tmp_path) -> None:
    env = {"IOC_CACHE_DIR": str(tmp_path / "cache")}
    first = _ioc("reference", "--subject", "s02", "--json", env=env)
    assert first.returncode == 0, first.stderr
    entries = [p for p in (tmp_path / "cache").rglob("*") if p.is_file()]
    assert entries
    for entry in entries:
        with open(entry, "r+b") as fh:
            fh.truncate(100)
    again = _ioc("reference", "--subject", "s02", "--json", env=env)
    assert again.returncode == 0 and "Traceback" not in again.stderr
    assert all(f"the cache entry {entry} does not load" in again.stderr for entry in entries)
    assert _results(again.stdout) == _results(first.stdout)
    assert all(entry.stat().st_size > 100 for entry in entries)  # healed: written again whole


def test_two_identical_runs_at_once_both_succeed_with_one_entry(tmp_path) -> None:
    env = {**os.environ, "IOC_CACHE_DIR": str(tmp_path / "cache")}
    command = [sys.executable, "-m", "ioc", "reference", "--subject", "s02", "--json"]
    runs = [subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
            for _ in range(2)]
    outputs = [run.communicate(timeout=300) for run in runs]
    assert [run.returncode for run in runs] == [0, 0], [err for _, err in outputs]
    assert _results(outputs[0][0]) == _results(outputs[1][0])
    files = [p.name for p in (tmp_path / "cache").rglob("*") if p.is_file()]
    assert len(files) == 1 and not any(name.endswith(".partial") for name in files)


def test_stale_partial_files_are_removed_and_fresh_ones_kept(tmp_path) -> None:
    stale, fresh = tmp_path / ".old.npz.x.partial", tmp_path / ".new.npz.y.partial"
    for partial in (stale, fresh):
        partial.write_bytes(b"cut short")
    old = time.time() - STALE_PARTIAL_S - 60
    os.utime(stale, (old, old))
    assert write_json(tmp_path / "entry.json", {"a": 1})
    assert not stale.exists() and fresh.exists()
    assert json.loads((tmp_path / "entry.json").read_text()) == {"a": 1}


def test_outputs_follow_the_umask(tmp_path) -> None:
    previous = os.umask(0o027)
    try:
        write_file(tmp_path / "entry.json", lambda tmp: tmp.write_text("{}"))
        write_directory(tmp_path / "out", lambda staging: (staging / "table.csv").write_text("a\n"))
    finally:
        os.umask(previous)
    assert (tmp_path / "entry.json").stat().st_mode & 0o777 == 0o640
    assert (tmp_path / "out").stat().st_mode & 0o777 == 0o750
    assert (tmp_path / "out" / "table.csv").stat().st_mode & 0o777 == 0o640


@pytest.mark.parametrize("kind", ["folder", "not utf-8"])
def test_a_weights_file_that_is_no_text_file_is_refused_by_name(tmp_path, kind) -> None:
    path = tmp_path / "weights.json"
    if kind == "folder":
        path.mkdir()
    else:
        path.write_bytes(b'\xff\xfe{"a1_com": 1}')
    res = _ioc("simulate", "--subject", "s02", "--weights", str(path))
    expected = "is a folder" if kind == "folder" else "is not UTF-8 text"
    assert res.returncode == 2 and f"weights file {path} {expected}" in res.stderr
    assert "Traceback" not in res.stderr


def _read_terminal(fd: int, until: str | None = None) -> str:
    """What a process wrote to a pseudo-terminal: up to the text `until`, or all of it once it closed."""
    text = ""
    while until is None or until not in text:
        try:
            chunk = os.read(fd, 4096)
        except OSError:  # the other end closed
            break
        if not chunk:
            break
        text += chunk.decode(errors="replace")
    return text


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_a_solve_exits_130_and_leaves_nothing_partial(tmp_path, sig) -> None:
    cache = tmp_path / "cache"
    warm = _ioc("reference", "--subject", "s02", env={"IOC_CACHE_DIR": str(cache)})  # so the solve starts at once
    assert warm.returncode == 0
    # stderr on a terminal, so that FDDP draws its bar: the signal goes in once an iteration is counted.
    terminal, stderr = pty.openpty()
    run = subprocess.Popen([sys.executable, "-m", "ioc", "simulate", "--subject", "s02", "--no-cache"],
                           stdout=subprocess.PIPE, stderr=stderr, text=True,
                           env={**os.environ, "IOC_CACHE_DIR": str(cache)})
    os.close(stderr)
    err = _read_terminal(terminal, until=", cost ")  # the bar's cost: an iteration is done
    assert re.search(r"FDDP: \d+it \[.*, cost ", err), err
    run.send_signal(sig)
    out = run.stdout.read()
    run.wait(timeout=60)
    err += _read_terminal(terminal)
    os.close(terminal)
    assert run.returncode == 130 and err.rstrip().endswith("interrupted") and "Traceback" not in err, err
    assert out == "" and not (cache / "simulation").exists()
    assert not [p for p in cache.rglob("*.partial")]


def test_stopping_a_pool_at_once_ends_its_workers_mid_solve() -> None:
    from ioc.assets import load_weights
    from ioc.simulation.simulate import build_simulation

    from forward.solver_pool import SolverPool, SolveTask

    problem = build_simulation("s02", "normal", load_weights("paper")).problem
    pool = SolverPool(problem, workers=2, max_iterations=1000)
    futures = [pool.submit(SolveTask(load_weights("paper"))) for _ in range(2)]
    time.sleep(2.0)
    processes = list(pool._executor._processes.values())
    assert not any(f.done() for f in futures) and all(p.is_alive() for p in processes)
    pool.close(wait=False)
    assert not any(p.is_alive() for p in processes)
    assert all(f.cancelled() or f.exception() is not None for f in futures)


def test_a_busy_machine_gets_one_thread_per_solve() -> None:
    from forward.threads import busy_elsewhere, usable_threads

    spinners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        time.sleep(0.5)
        assert busy_elsewhere() >= 2 and usable_threads(2) == 1
    finally:
        for spinner in spinners:
            spinner.kill()
            spinner.wait()
    assert usable_threads(1) == 1 and usable_threads(8) <= len(os.sched_getaffinity(0))


def test_a_participant_mass_in_grams_is_refused_with_the_allowed_range(tmp_path) -> None:
    import shutil

    from ioc.paths import data_dir

    table = tmp_path / "schreiber2019" / "participants.csv"
    table.parent.mkdir()
    shutil.copy(data_dir() / "schreiber2019" / "participants.csv", table)
    rows = table.read_text().splitlines()
    header = rows[0].split(",")
    first = rows[1].split(",")
    first[header.index("mass_kg")] = "72000"
    table.write_text("\n".join([rows[0], ",".join(first), *rows[2:]]) + "\n")
    res = _ioc("subjects", env={"IOC_DATA_DIR": str(tmp_path)})
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert f"participants table {table} is malformed: subject s01: mass_kg 72000 is outside [25, 250] kg" in res.stderr
