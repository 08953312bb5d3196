"""Anatomical landmarks of a static trial: the pelvic and thoracic frames, the hip centres, and
the landmarks a sparse marker set lacks, estimated from those it has.
"""

from __future__ import annotations

import numpy as np

from ioc.errors import IocError
from ioc.mocap.marker_map import held_groups, sacral

SIDES = (("right", "R"), ("left", "L"))


class SparseMarkerSetError(IocError):
    """The markers of a trial cannot determine a segment."""


def unit(v: np.ndarray) -> np.ndarray:
    """v scaled to length one."""
    return v / np.linalg.norm(v)


def mid(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The midpoint of a and b."""
    return 0.5 * (a + b)


class Landmarks:
    """Static-trial marker positions with errors that name the missing marker and segment."""

    def __init__(self, markers: dict[str, np.ndarray], source: str) -> None:
        self.markers = {k: np.asarray(v, float) for k, v in markers.items() if np.isfinite(v).all()}
        self.source = source

    def __call__(self, name: str, segment: str) -> np.ndarray:
        if name not in self.markers:
            raise SparseMarkerSetError(
                f"{self.source}: marker {name!r} is missing, so segment {segment!r} cannot be "
                "scaled; the static trial must show the landmarks ioc/docs/own-data.md lists for each segment"
            )
        return self.markers[name]

    def posterior_pelvis(self) -> np.ndarray:
        """The midpoint of the two PSIS, or the sacral marker that stands for it."""
        if sacral(self.markers):
            return self.markers["SACR"]
        return mid(self("R_IPS", "pelvis"), self("L_IPS", "pelvis"))


def pelvic_frame(lm: Landmarks) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Mid-ASIS origin, rotation (columns: forward, left, up), pelvis width and depth in metres."""
    r_ias, l_ias = lm("R_IAS", "pelvis"), lm("L_IAS", "pelvis")
    mid_ips = lm.posterior_pelvis()
    origin = mid(r_ias, l_ias)
    left = unit(l_ias - r_ias)
    forward = unit((origin - mid_ips) - np.dot(origin - mid_ips, left) * left)
    up = np.cross(forward, left)
    width = float(np.linalg.norm(r_ias - l_ias))
    depth = float(np.linalg.norm(origin - mid_ips))
    return origin, np.column_stack([forward, left, up]), width, depth


def hip_centres(lm: Landmarks) -> dict[str, np.ndarray]:
    """Hip joint centres by Harrington et al. (2007), from pelvis width and depth."""
    origin, rot, width, depth = pelvic_frame(lm)
    x = -0.24 * depth - 0.0099
    z = -0.30 * width - 0.0109
    y = 0.33 * width + 0.0073
    return {"right": origin + rot @ [x, -y, z], "left": origin + rot @ [x, y, z]}


def thorax_axes(lm: Landmarks) -> tuple[np.ndarray, np.ndarray]:
    """ISB thorax axes (up, right) from C7, jugular notch, xiphoid and T10."""
    upper = mid(lm("SJN", "thorax"), lm("CV7", "thorax"))
    lower = mid(lm("SXS", "thorax"), lm("TV10", "thorax"))
    up = unit(upper - lower)
    right = unit(np.cross(lower - upper, lm("SJN", "thorax") - upper))
    right = unit(right - np.dot(right, up) * up)
    return up, right


# Distance of each medial landmark from its lateral twin, per metre of height: the means over the
# 36 sides of the shipped static trials (SD in brackets, in mm at 1.75 m).
KNEE_WIDTH_PER_HEIGHT = 0.0769  # FLE-FME (13.6)
ANKLE_WIDTH_PER_HEIGHT = 0.0541  # FAL-TAM (3.6)
ELBOW_WIDTH_PER_HEIGHT = 0.0485  # HLE-HME (10.8)
# Under 10 degrees of elbow flexion the arm's plane is too ill-defined to give the elbow's axis.
_BENT_ARM_SIN = np.sin(np.radians(10.0))


def estimated_landmarks(markers: dict[str, np.ndarray], height_m: float, source: str) -> dict[str, np.ndarray]:
    """Medial landmarks a sparse marker set (e.g. Plug-in Gait) lacks, placed from their lateral twins.

    Each is its lateral twin moved medially by the width above along an estimate of the joint's
    medio-lateral axis, made perpendicular to the segment: for the knee, the mean of the pelvis's
    and the foot's (across the heel-to-second-metatarsal line) medio-lateral axes; for the ankle,
    the foot's; for the elbow, the normal of the shoulder-elbow-wrist plane, or the thorax's axis
    when the arm hangs straight. On the 36 sides of the shipped static trials these axes are 5.6,
    8.4 and 11.9 degrees from the epicondyle and malleolus axes on average. Without the first and
    fifth metatarsal heads the second stands for their midpoint (with one of them, the other is
    placed from it: `_metatarsal_heads`); without the fifth metacarpal head the second alone gives the hand's axis.
    """
    lm = Landmarks(markers, source)
    out: dict[str, np.ndarray] = {}
    hips = hip_centres(lm)
    _, pelvis, _, _ = pelvic_frame(lm)
    held = held_groups(lm.markers)

    def medial(lateral_name: str, proximal: np.ndarray, axis: np.ndarray, width: float) -> np.ndarray:
        lateral = lm(lateral_name, "")
        along = unit(lateral - proximal)
        axis = unit(axis - np.dot(axis, along) * along)
        return lateral - width * height_m * axis

    for side, s in SIDES:
        outward = -pelvis[:, 1] if side == "right" else pelvis[:, 1]
        heel = lm(f"{s}_FCC", f"{side}_foot")
        out.update(_metatarsal_heads(lm, s, heel))
        if f"{s}_FM1" not in lm.markers and f"{s}_FM5" not in lm.markers:
            out[f"{s}_FM1"] = out[f"{s}_FM5"] = lm(f"{s}_FM2", f"{side}_foot")
        heads = {**lm.markers, **out}
        toe = heads.get(f"{s}_FM2", mid(heads[f"{s}_FM1"], heads[f"{s}_FM5"]))
        foot = unit(np.cross((toe - heel) * [1.0, 1.0, 0.0], [0.0, 0.0, 1.0]))
        foot *= np.sign(np.dot(foot, outward))
        if f"{s}_FME" not in lm.markers:
            out[f"{s}_FME"] = medial(f"{s}_FLE", hips[side], outward + foot, KNEE_WIDTH_PER_HEIGHT)
        if f"{s}_TAM" not in lm.markers:
            out[f"{s}_TAM"] = medial(f"{s}_FAL", lm(f"{s}_FLE", f"{side}_thigh"), foot, ANKLE_WIDTH_PER_HEIGHT)
        if f"{s}_HME" not in lm.markers and f"{side}_arm" not in held:  # a held arm needs no elbow axis
            shoulder, elbow = lm(f"{s}_SAE", f"{side}_clavicle"), lm(f"{s}_HLE", f"{side}_upperarm")
            wrist = mid(lm(f"{s}_RSP", f"{side}_forearm"), lm(f"{s}_UHE", f"{side}_forearm"))
            _, thorax_right = thorax_axes(lm)
            outward_arm = thorax_right if side == "right" else -thorax_right
            normal = np.cross(elbow - shoulder, wrist - elbow)
            bent = np.linalg.norm(normal) > _BENT_ARM_SIN * np.linalg.norm(elbow - shoulder) * np.linalg.norm(wrist - elbow)
            axis = normal * np.sign(np.dot(normal, outward_arm)) if bent else outward_arm
            out[f"{s}_HME"] = medial(f"{s}_HLE", shoulder, axis, ELBOW_WIDTH_PER_HEIGHT)
        if f"{s}_HM5" not in lm.markers and f"{s}_HM2" in lm.markers:
            out[f"{s}_HM5"] = lm.markers[f"{s}_HM2"]
    return out


# The midpoint of the first and fifth metatarsal heads seen from the heel: the heel-to-head line
# of one head turned by this angle (medially for the fifth, laterally for the first) and scaled
# by this ratio. Means over the 36 sides of the shipped static trials (SD 1.1 and 0.9 degrees,
# 0.025 and 0.020); on them the estimated midpoint lands 4.7 mm (max 13) and 4.2 mm (max 12)
# from the real one.
_TOE_TURN_DEG = {"FM5": 19.56, "FM1": -17.31}
_TOE_REACH = {"FM5": 1.0087, "FM1": 0.8965}


def _metatarsal_heads(lm: Landmarks, s: str, heel: np.ndarray) -> dict[str, np.ndarray]:
    """The first or fifth metatarsal head, when only the other of the two is there."""
    have = [m for m in ("FM1", "FM5") if f"{s}_{m}" in lm.markers]
    if len(have) != 1:
        return {}
    (given,) = have
    head = lm.markers[f"{s}_{given}"]
    # Turning counterclockwise (seen from above) is medial for the right foot, lateral for the left.
    angle = np.radians(_TOE_TURN_DEG[given] * (1.0 if s == "R" else -1.0))
    reach = (head - heel)[:2] * _TOE_REACH[given]
    turned = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]) @ reach
    centre = head.copy()
    centre[:2] = heel[:2] + turned
    other = "FM5" if given == "FM1" else "FM1"
    return {f"{s}_{other}": 2.0 * centre - head}
