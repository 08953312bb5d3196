"""Detected gait events against the events marked in the c3d files, over a cohort's trials."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import pandas as pd

from ioc.mocap.trial_files import read_trial
from ioc.mocap.events import detect_events
from ioc.mocap.subjects import Subject

COLUMNS = ("subject", "trial", "side", "kind", "marked_s", "detected_s", "error_ms", "source")


def event_errors(subjects: Iterable[Subject], trials: Iterable[str]) -> pd.DataFrame:
    """One row per marked event: the detected event of the same foot and kind nearest to it."""
    rows = []
    trials = tuple(trials)
    for subject in subjects:
        for name in trials:
            trial = read_trial(subject.trial_path(name), marker_map=subject.marker_map)
            detected = detect_events(trial)
            for marked in trial.events:
                same = [e for e in detected if e.side == marked.side and e.kind == marked.kind]
                nearest = min(same, key=lambda e: abs(e.time_s - marked.time_s), default=None)
                rows.append({
                    "subject": subject.id, "trial": name, "side": marked.side, "kind": marked.kind,
                    "marked_s": marked.time_s,
                    "detected_s": np.nan if nearest is None else nearest.time_s,
                    "error_ms": np.nan if nearest is None else 1e3 * (nearest.time_s - marked.time_s),
                    "source": "none" if nearest is None else nearest.source,
                })
    return pd.DataFrame(rows, columns=list(COLUMNS))


def error_summary(errors: pd.DataFrame) -> pd.DataFrame:
    """Count, mean signed, mean absolute and largest absolute error (ms) by kind and source, and overall."""
    def stats(frame: pd.DataFrame) -> dict:
        e = frame["error_ms"]
        return {"events": len(frame), "missed": int(e.isna().sum()), "mean_ms": e.mean(),
                "mean_abs_ms": e.abs().mean(), "max_abs_ms": e.abs().max()}

    rows = [{"kind": kind, "source": source, **stats(group)}
            for (kind, source), group in errors.groupby(["kind", "source"], sort=True)]
    rows.append({"kind": "all", "source": "all", **stats(errors)})
    return pd.DataFrame(rows)
