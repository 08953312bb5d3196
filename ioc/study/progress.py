"""Progress of a long step for a log file: a line when it starts and at least every HEARTBEAT_S while it runs.

On a terminal the solver's own bars (tqdm) show progress; in a log (stderr redirected, a cluster
job) a \\r-updated bar is noise, so a step says what it is doing in whole lines instead.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable
from contextlib import contextmanager

HEARTBEAT_S = 30.0


@contextmanager
def reported(label: str, status: Callable[[], str] | None = None, enabled: bool = True,
             heartbeat: bool = True, every_s: float = HEARTBEAT_S, stream=None):
    """Print `label` now, then (with `heartbeat`) `label, <status>, <elapsed> s` every `every_s` until the block ends."""
    stream = stream or sys.stderr
    if not enabled:
        yield
        return
    started = time.perf_counter()
    print(f"  {label}...", file=stream, flush=True)
    done = threading.Event()

    def beat() -> None:
        while not done.wait(every_s):
            detail = ""
            if status is not None:
                try:
                    detail = status()
                except Exception:  # a status read mid-update is skipped, never fatal
                    detail = ""
            extra = f", {detail}" if detail else ""
            print(f"  {label}{extra}, {time.perf_counter() - started:.0f} s", file=stream, flush=True)

    thread = threading.Thread(target=beat, name=f"progress: {label}", daemon=True)
    if heartbeat:
        thread.start()
    try:
        yield
    finally:
        done.set()
        if heartbeat:
            thread.join()
