"""Gait cycles on one leading foot: a cohort's curves are averaged side by side only once aligned.

A cycle starts at a foot flat, of either foot (s02's on the left, s07's on the right), so "the
right knee" of two subjects can be one in stance and the other in swing. Mirroring a cycle that
starts on the other foot swaps each angle's side and turns the sign of the angles whose + is a
side (pelvis obliquity, right side up; pelvis rotation, towards the left).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence

SIDED_SIGNS = ("pelvis_obliquity", "pelvis_rotation")


def lead_foot(phases: Sequence[Mapping]) -> str:
    """'RF' or 'LF': the foot a cycle's phases start with (its first phase's name ends with it)."""
    return str(phases[0]["name"])[-2:] if phases else ""


def mirrored_name(name: str) -> str:
    """An angle's name on the other side (knee_r_flexion -> knee_l_flexion); a middle angle unchanged."""
    return re.sub(r"_([rl])_", lambda side: "_l_" if side.group(1) == "r" else "_r_", name)


def mirrored(curves: Mapping[str, Sequence[float]]) -> dict[str, list[float]]:
    """One gait's curves ({angle: values}) as the mirror-image gait would draw them."""
    return {mirrored_name(n): [-v for v in c] if n in SIDED_SIGNS else list(c) for n, c in curves.items()}
