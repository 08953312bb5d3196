"""Progress on long steps: a tqdm bar with ETA on a terminal, whole lines (never a redrawn bar) in a log."""

from __future__ import annotations

import os
import pty
import re
import subprocess
import sys

COHORT = [sys.executable, "-m", "ioc", "report", "--subjects", "s02", "s05", "--max-iterations", "3",
          "--workers", "2"]


def test_a_cohort_in_a_log_says_each_finished_task_in_a_line() -> None:
    res = subprocess.run(COHORT, capture_output=True, text=True, timeout=600, check=False)
    assert res.returncode == 3, res.stderr  # 3 iterations do not converge: the exit says so
    assert "\r" not in res.stderr, res.stderr
    lines = res.stderr.splitlines()
    assert "  0/2 done" in lines
    done = [line for line in lines if re.fullmatch(r"  [12]/2 done: s0[25], \d+ s", line)]
    assert len(done) == 2 and {line[-1] for line in done}, lines


def test_on_a_terminal_a_cohort_draws_a_bar_with_its_eta() -> None:
    master, slave = pty.openpty()
    run = subprocess.Popen(COHORT, stdout=subprocess.PIPE, stderr=slave, stdin=subprocess.DEVNULL)
    os.close(slave)
    seen = b""
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:  # the terminal is closed once every process holding it has exited
            break
        if not chunk:
            break
        seen += chunk
    run.wait(timeout=600)
    os.close(master)
    text = seen.decode(errors="replace")
    assert run.returncode == 3, text
    # tqdm's bar: tasks done of 2, elapsed<remaining, redrawn in place.
    assert re.search(r"tasks: +\d+%\|.*\| [012]/2 \[\d\d:\d\d<[\d:?]+", text), text
    assert "\r" in text and "  0/2 done" not in text
