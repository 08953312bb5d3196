"""`ioc fit --cohort`'s files: the cohort table, every subject's summary, the weights figure."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from forward.weights import COST_NAMES
from ioc.atomic import json_safe, write_directory
from ioc.outputs.reference import FLOAT_FORMAT


def write_cohort(summaries: list[dict], table: pd.DataFrame, stats: dict, out_dir: Path) -> list[Path]:
    """cohort.csv, cohort.json (every subject's summary) and the weights figure; all or none."""
    def fill(staging: Path) -> None:
        table.to_csv(staging / "cohort.csv", index=False, float_format=FLOAT_FORMAT)
        (staging / "cohort.json").write_text(json.dumps(json_safe({**stats, "subjects": summaries}), indent=2) + "\n")
        weights_by_subject_figure(table, summaries[0]["paper_weights"], staging / "weights_by_subject.png")

    return write_directory(out_dir, fill)


def weights_by_subject_figure(table: pd.DataFrame, paper: dict, path: Path) -> None:
    """Each subject's fitted weights (dots) against the paper's (bars), log scale."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4.5))
    x = np.arange(len(COST_NAMES))
    ax.bar(x, [paper[n] for n in COST_NAMES], 0.6, color="0.85", label="paper")
    for i, row in table.iterrows():
        jitter = (i - (len(table) - 1) / 2) * 0.04
        ax.plot(x + jitter, [max(row[n], 1e-12) for n in COST_NAMES], "o", ms=4, label=row["subject"])
    ax.set_yscale("log")
    ax.set_xticks(x, COST_NAMES, rotation=20)
    ax.set_ylabel("weight")
    ax.set_title("fitted weights per subject")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
