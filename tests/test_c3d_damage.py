"""Damaged c3d files are refused quickly and clearly: never a hang, never a traceback.

ezc3d loops forever on some damaged files, so every damaged file is read in a child process
with a timeout: a hang fails the test instead of freezing the suite.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ioc.errors import DataFileError
from ioc.mocap.c3d_check import BLOCK_BYTES, check_c3d

DATA = Path(__file__).resolve().parents[1] / "data"
S02 = DATA / "schreiber2019" / "c3d" / "2014004"
S02_FILES = {"static": S02 / "2014004_ST.c3d", "normal": S02 / "2014004_C4_02.c3d",
             "fast": S02 / "2014004_C5_01.c3d"}  # fmt: skip
CUTS = (0, 600, 1_184, 1_500, 2_000, 9_000, 50_000, 200_000)
SECTIONS = ("header", "parameters", "data")
NOISE_BYTES = 32
SEEDS = (0, 1, 2)

# Reads each file given on the command line and prints one JSON line per file as soon as it is
# done, so that the output up to a hang tells which file hung.
_READER = """
import json, sys, traceback, warnings
from pathlib import Path
from ioc.errors import DataFileError
from ioc.mocap.c3d import read_trial
for name in sys.argv[1:]:
    path = Path(name)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            read_trial(path, require_events=not path.name.endswith("_ST.c3d"))
            outcome, message = "trial", ""
        except DataFileError as error:
            outcome, message = "refused", str(error)
        except Exception:
            outcome, message = "crash", traceback.format_exc()
    print(json.dumps({"path": name, "outcome": outcome, "message": message,
                      "warnings": [str(w.message) for w in caught]}), flush=True)
"""


def _sections(raw: bytes) -> dict[str, tuple[int, int]]:
    """Byte ranges [start, end) of the header, the parameter section and the data of a c3d."""
    start = (raw[0] - 1) * BLOCK_BYTES
    end = start + raw[start + 2] * BLOCK_BYTES
    return {"header": (0, BLOCK_BYTES), "parameters": (start, end), "data": (end, len(raw))}


def _noisy(raw: bytes, section: str, seed: int, n_bytes: int = NOISE_BYTES) -> bytes:
    """The file with n_bytes random bytes written at random places of one of its sections."""
    rng = np.random.default_rng(seed)
    start, end = _sections(raw)[section]
    places = rng.integers(start, end, n_bytes)
    out = np.frombuffer(raw, dtype=np.uint8).copy()
    out[places] = rng.integers(0, 256, n_bytes, dtype=np.uint8)
    return out.tobytes()


# Cuts at or past a file's end leave it intact: the 2,368-byte static trial only gets the first 5.
CUT_CASES = [(trial, n) for trial in ("static", "normal") for n in CUTS
             if n < S02_FILES[trial].stat().st_size]  # fmt: skip
NOISE_CASES = [(trial, section, seed) for trial in ("static", "normal") for section in SECTIONS
               for seed in SEEDS]  # fmt: skip


def _read_in_child(paths: list[Path], timeout_s: float) -> dict[str, dict]:
    """read_trial on each file in one child process: path -> outcome, message, warnings."""
    try:
        done = subprocess.run([sys.executable, "-c", _READER, *map(str, paths)],
                              capture_output=True, text=True, timeout=timeout_s)
        output = done.stdout
    except subprocess.TimeoutExpired as expired:
        output = expired.stdout.decode() if isinstance(expired.stdout, bytes) else expired.stdout or ""
    results = {r["path"]: r for r in map(json.loads, output.splitlines())}
    if len(results) < len(paths):
        hung = paths[len(results)]
        pytest.fail(f"reading {hung.name} did not finish within the {timeout_s} s for all files")
    return results


@pytest.fixture(scope="module")
def damaged_reads(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple, dict]:
    """Every cut and noise case written to a file and read once: case -> what read_trial did."""
    folder = tmp_path_factory.mktemp("damaged")
    files: dict[tuple, Path] = {}
    for trial, n in CUT_CASES:
        files[trial, n] = folder / f"cut{n}_{S02_FILES[trial].name}"
        files[trial, n].write_bytes(S02_FILES[trial].read_bytes()[:n])
    for trial, section, seed in NOISE_CASES:
        files[trial, section, seed] = folder / f"{section}{seed}_{S02_FILES[trial].name}"
        files[trial, section, seed].write_bytes(_noisy(S02_FILES[trial].read_bytes(), section, seed))
    # The 31 files read in seconds; the budget only tells a hang (ezc3d looping) from a slow machine.
    results = _read_in_child(list(files.values()), timeout_s=300.0)
    return {case: results[str(path)] for case, path in files.items()}


@pytest.mark.parametrize(("trial", "n_bytes"), CUT_CASES)
def test_truncated_file_is_refused_as_damaged(damaged_reads, trial, n_bytes) -> None:
    result = damaged_reads[trial, n_bytes]
    assert result["outcome"] == "refused", result
    assert result["path"] in result["message"] and "damaged" in result["message"]
    assert "intact copy" in result["message"]
    assert not result["warnings"], result


@pytest.mark.parametrize(("trial", "section", "seed"), NOISE_CASES)
def test_noise_is_refused_or_harmless(damaged_reads, trial, section, seed) -> None:
    """Noise the format shows is refused as damage; noise it cannot show reads as a trial."""
    result = damaged_reads[trial, section, seed]
    assert result["outcome"] in ("refused", "trial"), result["message"]
    if result["outcome"] == "refused":
        assert result["path"] in result["message"] and "damaged" in result["message"], result
    assert not result["warnings"], result


def test_most_noise_is_caught(damaged_reads) -> None:
    """Every section's noise is caught in most cases, or the checks above would be vacuous."""
    for section in SECTIONS:
        outcomes = [damaged_reads[t, s, seed]["outcome"] for t, s, seed in NOISE_CASES if s == section]
        assert outcomes.count("refused") > len(outcomes) / 2, (section, outcomes)


def test_cut_in_the_parameters_is_refused_before_ezc3d_loops(tmp_path: Path, monkeypatch) -> None:
    import ezc3d

    from ioc.mocap.c3d import read_trial

    path = tmp_path / "cut.c3d"
    path.write_bytes(S02_FILES["static"].read_bytes()[:1_184])

    def looping(*_args, **_kwargs):  # what ezc3d does on this file: never return
        raise AssertionError("ezc3d was given a file the check should have refused")

    monkeypatch.setattr(ezc3d, "c3d", looping)
    with pytest.raises(DataFileError, match=r"cut\.c3d: the header announces 2 parameter blocks "
                       r"from byte 512 but the file ends at 1184 bytes; the file is damaged"):
        read_trial(path)


def test_dense_data_noise_names_the_marker_and_frame(tmp_path: Path) -> None:
    """Before the checks, this file failed in the gait events after an 'All-NaN slice' warning."""
    path = tmp_path / "noisy.c3d"
    path.write_bytes(_noisy(S02_FILES["normal"].read_bytes(), "data", seed=1, n_bytes=2_000))
    result = _read_in_child([path], timeout_s=30.0)[str(path)]
    assert result["outcome"] == "refused" and not result["warnings"], result
    assert result["message"].startswith(
        f"{path}: marker 'L_IAS' is beyond any capture volume in 4 of its 172 frames, first in "
        "frame 9 at (1.01, -7.34e+17, 0.932) m; the file is damaged."
    )


def test_every_shipped_c3d_passes_the_check() -> None:
    files = sorted(DATA.rglob("*.c3d"))
    assert len(files) == 54
    for path in files:
        check_c3d(path)


def test_a_file_rewritten_by_ezc3d_passes_the_check(tmp_path: Path) -> None:
    """ezc3d writes -1 as the header's scale of float data, not the POINT:SCALE value."""
    import ezc3d

    path = tmp_path / "rewritten.c3d"
    ezc3d.c3d(str(S02_FILES["normal"])).write(str(path))
    check_c3d(path)


def _s02_data_copy(root: Path) -> Path:
    """A data folder holding s02's files only (all that `ioc reference --subject s02` reads)."""
    data = root / "data"
    shutil.copytree(S02, data / S02.relative_to(DATA))
    shutil.copy(DATA / "schreiber2019" / "participants.csv", data / "schreiber2019")
    return data


def test_a_walking_trial_given_as_static_is_refused(tmp_path: Path, monkeypatch) -> None:
    from ioc.mocap.pipeline import build_reference

    data = _s02_data_copy(tmp_path)
    static = data / S02_FILES["static"].relative_to(DATA)
    static.write_bytes(S02_FILES["normal"].read_bytes())
    monkeypatch.setenv("IOC_DATA_DIR", str(data))
    with pytest.raises(DataFileError) as refused:
        build_reference("s02", "normal", use_cache=False)
    assert str(refused.value) == (
        f"subject s02: the static trial {static} is not a standing trial: its pelvis travels 204 cm "
        "(more than 5 cm) over its 172 frames. The calibration averages each marker over the static "
        "trial; give a trial of the subject standing still as its static_trial."
    )


def _fuzz_cases() -> list[tuple[str, str, bytes]]:
    """(trial, case, damaged bytes): 20 cuts over each of s02's files' sections, and noise."""
    cases = []
    for trial, path in S02_FILES.items():
        raw = path.read_bytes()
        sections = _sections(raw)
        cuts = [int(n) for section, count in (("header", 4), ("parameters", 6), ("data", 10))
                for n in np.linspace(*sections[section], count, endpoint=False)]  # fmt: skip
        assert len(set(cuts)) == 20
        cases += [(trial, f"cut at {n}", raw[:n]) for n in cuts]
        cases += [(trial, f"noise in the {s}", _noisy(raw, s, seed=7)) for s in SECTIONS]
    return cases


# Runs `ioc`'s main() on each damaged file in one process (the CLI's imports once, not 69 times),
# one JSON line per case. SIGALRM is left at its default action: a case that hangs (in C++, where
# no Python handler would run) kills the process, and the lines printed so far tell which one.
_FUZZ_DRIVER = """
import contextlib, importlib.util, io, json, signal, sys, traceback
from pathlib import Path
spec = importlib.util.spec_from_file_location("damage", sys.argv[1])
damage = importlib.util.module_from_spec(spec)
spec.loader.exec_module(damage)
from ioc.cli.main import main
data = Path(sys.argv[2])
for trial, case, raw in damage._fuzz_cases():
    target = data / damage.S02_FILES[trial].relative_to(damage.DATA)
    target.write_bytes(raw)
    walk = "fast" if trial == "fast" else "normal"
    err = io.StringIO()
    signal.alarm(60)
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(["reference", "--subject", "s02", "--trial", walk, "--no-cache"])
        except BaseException:
            code, _ = -1, traceback.print_exc()
    signal.alarm(0)
    target.write_bytes(damage.S02_FILES[trial].read_bytes())
    print(json.dumps({"file": target.name, "case": case, "exit": code, "stderr": err.getvalue()}), flush=True)
"""


@pytest.mark.slow
def test_fuzz_the_cli_with_damaged_files(tmp_path: Path) -> None:
    """`ioc reference` on each damaged s02 file: done (0) or refused naming the file (2), never a hang or traceback."""
    data = _s02_data_copy(tmp_path)
    env = {**os.environ, "IOC_DATA_DIR": str(data), "IOC_CACHE_DIR": str(tmp_path / "cache")}
    done = subprocess.run([sys.executable, "-c", _FUZZ_DRIVER, __file__, str(data)], capture_output=True, text=True,
                          env=env, timeout=600)
    results = [json.loads(line) for line in done.stdout.splitlines()]
    assert done.returncode == 0 and len(results) == len(_fuzz_cases()), (done.returncode, results[-1:], done.stderr)
    exits = []
    for r in results:
        where = f"{r['file']}, {r['case']}: exit {r['exit']}\n{r['stderr']}"
        assert r["exit"] in (0, 2) and "Traceback" not in r["stderr"], where
        if r["exit"] == 2:
            assert r["file"] in r["stderr"], where
        if r["case"].startswith("cut"):
            assert r["exit"] == 2 and "damaged" in r["stderr"], where
        exits.append(r["exit"])
    print(f"fuzz: {exits.count(0)} exit 0, {exits.count(2)} exit 2")
