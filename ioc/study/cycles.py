"""Every complete gait cycle of a trial: one reference per cycle, and what they share (`ioc reference --cycle all`)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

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


def write_cycle_outputs(refs: Sequence[Reference], out: Path, contacts: str, figure_format: str) -> list[Path]:
    """rom_cycles.csv and, per cycle, `cycle_<k>/` with `ioc reference --out`'s files; all or nothing."""
    from ioc.outputs.reference import FLOAT_FORMAT, reference_tables, write_reference_figures
    from ioc.storage.atomic import write_directory

    def fill(staging: Path) -> None:
        rom_table(refs).to_csv(staging / "rom_cycles.csv", index=False, float_format=FLOAT_FORMAT)
        for k, ref in enumerate(refs, start=1):
            folder = staging / f"cycle_{k}"
            folder.mkdir()
            tables = reference_tables(ref, contacts)
            for name, table in tables.items():
                table.to_csv(folder / name, index=False, float_format=FLOAT_FORMAT)
            write_reference_figures(ref, folder, tables, figure_format)

    return write_directory(out, fill)
