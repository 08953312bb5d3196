"""Every complete gait cycle of a trial: one reference per cycle, and what they share (`ioc reference --cycle all`)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from ioc.mocap.reference import Reference


def cycles_summary(summaries: Sequence[dict]) -> dict:
    """The cycles' reference summaries, their number and each Table I rotation's ROM mean and SD over them."""
    names = list(summaries[0]["rom_deg"])
    roms = np.array([[s["rom_deg"][n] for n in names] for s in summaries])
    # With one cycle there is no spread to report: its SD is null, not 0.
    sd = roms.std(axis=0, ddof=1).tolist() if len(summaries) > 1 else [None] * len(names)
    return {"n_cycles": len(summaries), "cycles": list(summaries),
            "rom_deg_mean": dict(zip(names, roms.mean(axis=0).tolist())), "rom_deg_sd": dict(zip(names, sd))}


def rom_table(refs: Sequence[Reference]) -> pd.DataFrame:
    """One row per cycle: its number, span (s from the trial's first frame), leading foot and Table I ROM (deg)."""
    rows = []
    for k, ref in enumerate(refs, start=1):
        summary = ref.summary()
        rows.append({"cycle": k, "start_s": ref.cycle["start_s"] - ref.time_s[0],
                     "end_s": ref.cycle["end_s"] - ref.time_s[0], "first_side": ref.cycle["first_side"],
                     **{f"{n}_rom_deg": v for n, v in summary["rom_deg"].items()}})
    return pd.DataFrame(rows)
