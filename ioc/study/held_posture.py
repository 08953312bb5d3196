"""The motion an unobserved trunk or arm is given: the cohort's mean pattern over the stride.

A lower-body marker set sees neither the trunk nor the arms. Their joints then follow the
shipped subjects' mean pattern (`ioc.mocap.held`): each joint's angle over the stride of its own
side's foot (the trunk's over the right foot's), from foot strike to foot strike, averaged over
the normal walks. The static pose holds them at the pattern's mean.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ioc.mocap.held import PATTERN_POINTS, stride_side
from ioc.mocap.marker_map import UPPER_BODY_GROUPS, held_joints
from ioc.storage.atomic import write_file


def strides(events: Sequence[dict], side: str) -> list[tuple[float, float]]:
    """(start, end) times of each stride of one foot ('r' or 'l'): from one of its strikes to the next."""
    strikes = sorted(e["time_s"] for e in events if e["side"] == side and e["kind"] == "strike")
    return list(zip(strikes[:-1], strikes[1:]))


def held_posture_table(subjects: Sequence[str], trial: str = "normal") -> dict:
    """Each upper-body joint's mean pattern (rad, PATTERN_POINTS over its side's stride) and mean, over the subjects."""
    from ioc.mocap.pipeline import build_reference

    joints = held_joints(UPPER_BODY_GROUPS)
    grid = np.linspace(0.0, 1.0, PATTERN_POINTS)
    curves: dict[str, list[np.ndarray]] = {j: [] for j in joints}
    for subject in subjects:
        ref = build_reference(subject, trial)
        model = ref.model()
        for joint in joints:
            q = ref.q[:, model.idx_qs[model.getJointId(joint)]]
            for start, end in strides(ref.cycle["events"], stride_side(joint)):
                curves[joint].append(np.interp(start + grid * (end - start), ref.time_s, q))
    patterns = {j: np.mean(c, axis=0) for j, c in curves.items()}
    return {
        "description": (f"The motion of each upper-body joint when a marker set leaves its segment unobserved: the "
                        f"mean over {len(subjects)} subjects' {trial} walks of its angle over the stride of its "
                        "side's foot (the trunk's: the right foot's), strike to strike, in PATTERN_POINTS steps; "
                        "joints_rad is the pattern's mean, the static pose's value (ioc dev held-posture)."),
        "subjects": list(subjects),
        "joints_rad": {j: round(float(p.mean()), 4) for j, p in patterns.items()},
        "pattern_rad": {j: [round(float(v), 4) for v in p] for j, p in patterns.items()},
        "sd_between_strides_rad": {j: round(float(np.std(c, axis=0).mean()), 4) for j, c in curves.items()},
    }


def write_held_posture(table: dict, path: Path) -> None:
    """Write the table as readable JSON (via a temporary file and rename)."""
    write_file(Path(path), lambda tmp: tmp.write_text(json.dumps(table, indent=1) + "\n"))
