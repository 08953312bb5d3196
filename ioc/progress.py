"""Progress of a long step: a bar with ETA on a terminal (tqdm), whole lines in a log.

On a terminal the solves, searches and cohorts draw tqdm bars (`terminal_bar`); in a log
(stderr redirected, a cluster job) a \\r-updated bar is noise, so a step prints a line when it
starts and at least every HEARTBEAT_S while it runs (`reported`).
"""

from __future__ import annotations

import shutil
import sys
import threading
import time
from collections.abc import Callable
from contextlib import contextmanager

# Under the 30 s a log line is promised at: a beat is printed a little after its time (measured 30.2 s apart).
HEARTBEAT_S = 25.0


def on_terminal() -> bool:
    """Whether stderr is a terminal (a bar can redraw itself there)."""
    return sys.stderr.isatty()


def terminal_bar(total: int | None, desc: str, unit: str = "it", enabled: bool = True):
    """A tqdm bar with its ETA on stderr when that is a terminal, else None (the caller prints lines)."""
    if not (enabled and on_terminal()):
        return None
    from tqdm import tqdm

    # A terminal that reports no size (a pseudo-terminal nobody sized) would get no bar from tqdm,
    # which reads its -1 rows as no room: it gets 80 x 24 instead.
    size = shutil.get_terminal_size()
    return tqdm(total=total, desc=f"  {desc}", unit=unit, file=sys.stderr, leave=False, ncols=size.columns,
                nrows=size.lines)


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
