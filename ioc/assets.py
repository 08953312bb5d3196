"""Named weight sets (models/cost_weights.json) and user weight files, checked on the way in."""

from __future__ import annotations

import json
from pathlib import Path

from forward.weights import CostWeights, PhaseWeights, Weights
from ioc.errors import IocError
from ioc.paths import models_dir

WEIGHTS_FILE = "cost_weights.json"
PROFILE_FILE = "posture_profile.json"
LIMITS_FILE = "joint_limits.csv"


class WeightsError(IocError):
    """A weight set that does not exist or a weights file that is not valid."""


def _weights_file() -> dict:
    return json.loads((models_dir() / WEIGHTS_FILE).read_text())


def weight_sets() -> dict[str, dict[str, float]]:
    """The named weight sets shipped in models/cost_weights.json."""
    return _weights_file()["sets"]


def posture_final_factor() -> float:
    """The paper's final-knot posture weight over a6, from models/cost_weights.json."""
    return float(_weights_file()["posture_final_factor"])


def posture_profile(model):
    """The posture term's per-DoF profile (models/posture_profile.json) for a model."""
    from forward.posture import PostureProfile, ProfileError

    try:
        return PostureProfile.from_json(models_dir() / PROFILE_FILE, model)
    except ProfileError as error:
        raise WeightsError(str(error)) from None


def joint_limits(model, mass_kg: float):
    """The admissible sets (models/joint_limits.csv) for a model, torques scaled to the body mass."""
    from forward.limits import JointLimits, LimitsError

    try:
        return JointLimits.from_csv(models_dir() / LIMITS_FILE, model, mass_kg)
    except LimitsError as error:
        raise WeightsError(str(error)) from None


def load_weights(name_or_path: str) -> Weights:
    """A named set ("paper", "paper-e6") or a JSON file of the six weights (or of one set per phase, as `ioc fit --weights-per phase` writes)."""
    sets = weight_sets()
    if name_or_path in sets:
        return CostWeights.from_dict(sets[name_or_path], f"weight set {name_or_path!r}")
    path = Path(name_or_path)
    if path.suffix.lower() != ".json" and not path.exists():
        raise WeightsError(f"unknown weight set {name_or_path!r}: use one of {', '.join(sets)} "
                           "or the path of a JSON file with a1_com ... a6_posture")
    if path.is_dir():
        raise WeightsError(f"weights file {path} is a folder: give a JSON file of a1_com ... a6_posture "
                           "(e.g. the weights.json that `ioc fit --out` writes)")
    try:
        values = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise WeightsError(f"weights file {path} does not exist") from None
    except UnicodeDecodeError as error:
        raise WeightsError(f"weights file {path} is not UTF-8 text (byte {error.start} is "
                           f"{error.object[error.start:error.start + 1]!r}): give a JSON file") from None
    except OSError as error:
        raise WeightsError(f"weights file {path} cannot be read ({error.strerror or error})") from None
    except json.JSONDecodeError as error:
        raise WeightsError(f"weights file {path} is not valid JSON: {error}") from None
    if isinstance(values, dict) and isinstance(values.get("weights"), dict):
        values = values["weights"]  # the weights.json that `ioc fit --out` writes
    if not isinstance(values, dict):
        raise WeightsError(f"weights file {path} must hold a JSON object of the six weights")
    try:
        return weights_from_dict(values, f"weights file {path}")
    except ValueError as error:
        raise WeightsError(f"{error}; the file needs all of a1_com ... a6_posture, numbers >= 0") from None


def weights_from_dict(values: dict, source: str) -> Weights:
    """The six weights, or one set of them per phase name (as `ioc fit --weights-per phase` fits)."""
    if values and all(isinstance(v, dict) for v in values.values()):
        return PhaseWeights.from_dict(values, source)
    return CostWeights.from_dict(values, source)
