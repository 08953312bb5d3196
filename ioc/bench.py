"""`ioc bench`: time the pipeline's steps on one subject (a table of numbers, never a test)."""

from __future__ import annotations

import time

from ioc.reference import ReferenceOptions


def run_bench(subject_id: str = "s02") -> list[dict]:
    """Rows {what, value, unit}: c3d reading, calibration and IK speed on the normal trial."""
    from ioc.mocap import read_trial
    from ioc.reference_pipeline import calibrate_subject, track_markers
    from ioc.subjects import get_subject

    subject = get_subject(subject_id)
    rows = []
    start = time.perf_counter()
    trial = read_trial(subject.trial_path("normal"))
    rows.append({"what": f"read c3d ({subject_id} normal)", "value": time.perf_counter() - start, "unit": "s"})
    start = time.perf_counter()
    sm, static = calibrate_subject(subject)
    rows.append({"what": "scale + calibrate (static trial)", "value": time.perf_counter() - start, "unit": "s"})
    model = sm.build()
    tracked = track_markers(sm, model, static, trial, ReferenceOptions())
    n = len(trial.time_s)
    rows.append({"what": f"IK over {n} frames", "value": tracked["ms_per_frame"], "unit": "ms/frame"})
    return rows
