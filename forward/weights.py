"""The weights of the paper's six costs and of the terms that keep a solution physical."""

from __future__ import annotations

import difflib
import math
from dataclasses import asdict, dataclass, fields

# The six criteria of Sec. V, in the paper's order; these names are the cost terms' names.
COST_NAMES = ("a1_com", "a2_swing_foot", "a3_clearance", "a4_toe_velocity", "a5_torque", "a6_posture")
# The library's candidate criteria (defined in forward.criteria.LIBRARY), in their one order.
LIBRARY_NAMES = ("joint_acceleration", "effort_strength", "mechanical_power", "head_rotation",
                 "angular_momentum", "landing_impulse", "knee_strike_extension")


def criteria_from_option(text: str) -> tuple[str, ...]:
    """The library criteria an option names: "paper" (none), "all", or names separated by commas."""
    if text == "paper":
        return ()
    if text == "all":
        return LIBRARY_NAMES
    names = [n.strip() for n in text.split(",") if n.strip()]
    for name in names:
        if name not in LIBRARY_NAMES:
            close = difflib.get_close_matches(name, LIBRARY_NAMES, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ValueError(f"unknown criterion {name!r}{hint}: use paper, all, or some of "
                             f"{', '.join(LIBRARY_NAMES)} separated by commas")
    if not names:
        raise ValueError("no criterion named: use paper, all, or library names separated by commas")
    return tuple(n for n in LIBRARY_NAMES if n in names)


def _check(values: dict[str, float], names: tuple[str, ...], what: str) -> None:
    """Raise ValueError naming the first weight that is missing, not a number or negative."""
    for name in names:
        value = values.get(name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{what}: weight {name!r} must be a number, got {value!r}")
        if not math.isfinite(value) or value < 0.0:
            raise ValueError(f"{what}: weight {name!r} must be finite and >= 0, got {value!r}")


@dataclass(frozen=True)
class CostWeights:
    """One weight per criterion of a named basis: the paper's six (a1..a6, Sec. V), always there,
    and any of the library's candidates (`forward.criteria.LIBRARY`), in `library` by name.

    The paper's basis is the six alone (`library` empty): such weights read, print, hash and key
    caches exactly as before the library existed.
    """

    a1_com: float
    a2_swing_foot: float
    a3_clearance: float
    a4_toe_velocity: float
    a5_torque: float
    a6_posture: float
    library: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        _check({n: getattr(self, n) for n in COST_NAMES}, COST_NAMES, "CostWeights")
        names = [name for name, _ in self.library]
        unknown = [n for n in names if n not in LIBRARY_NAMES]
        if unknown or len(set(names)) != len(names):
            raise ValueError(f"CostWeights: unknown or repeated criteria {', '.join(unknown) or names}; "
                             f"the library's are {', '.join(LIBRARY_NAMES)}")
        _check(dict(self.library), tuple(names), "CostWeights")
        # One order (the library's) whatever the order given, so equal weights compare equal.
        ordered = tuple((n, float(dict(self.library)[n])) for n in LIBRARY_NAMES if n in names)
        object.__setattr__(self, "library", ordered)

    @property
    def names(self) -> tuple[str, ...]:
        """The basis: the six, then the library criteria these weights have."""
        return COST_NAMES + tuple(name for name, _ in self.library)

    def __getitem__(self, name: str) -> float:
        return self.as_dict()[name]

    def as_dict(self) -> dict[str, float]:
        """Every weight of the basis by name (the six alone on the paper's basis)."""
        return {**{name: float(getattr(self, name)) for name in COST_NAMES}, **dict(self.library)}

    @classmethod
    def from_dict(cls, values: dict, what: str = "weights") -> CostWeights:
        """Weights from a mapping with the six names and any library criteria (a clear ValueError otherwise)."""
        unknown = sorted(set(values) - set(COST_NAMES) - set(LIBRARY_NAMES))
        if unknown:
            raise ValueError(f"{what}: unknown weight(s) {', '.join(unknown)}; expected {', '.join(COST_NAMES)} "
                             f"and any of the library's {', '.join(LIBRARY_NAMES)}")
        _check(values, COST_NAMES + tuple(n for n in LIBRARY_NAMES if n in values), what)
        return cls(**{name: float(values[name]) for name in COST_NAMES},
                   library=tuple((n, float(values[n])) for n in LIBRARY_NAMES if n in values))

    def with_criteria(self, values: dict[str, float]) -> CostWeights:
        """A copy with these weights set (library criteria join the basis)."""
        return CostWeights.from_dict({**self.as_dict(), **values})

    def scaled(self, factors: dict[str, float]) -> CostWeights:
        """A copy with some weights multiplied by the given factors."""
        values = self.as_dict()
        for name, factor in factors.items():
            values[name] *= factor
        return CostWeights.from_dict(values)

    def for_phase(self, phase: str) -> CostWeights:
        """The weights of a contact phase's knots: the same in every phase."""
        return self


@dataclass(frozen=True)
class PhaseWeights:
    """One set of a1..a6 per contact phase, by phase name (e.g. "flexing_LF")."""

    phases: tuple[str, ...]
    weights: tuple[CostWeights, ...]

    def __post_init__(self) -> None:
        if len(self.phases) != len(self.weights) or len(set(self.phases)) != len(self.phases) or not self.phases:
            raise ValueError(f"PhaseWeights: give one set of weights per distinct phase, got phases {self.phases} "
                             f"and {len(self.weights)} sets")
        if not all(isinstance(w, CostWeights) for w in self.weights):
            raise ValueError("PhaseWeights: every phase's weights must be CostWeights")
        if len({w.names for w in self.weights}) != 1:
            raise ValueError("PhaseWeights: every phase must weight the same criteria, got "
                             + "; ".join(f"{p}: {', '.join(w.names)}" for p, w in zip(self.phases, self.weights)))

    @classmethod
    def uniform(cls, weights: CostWeights, phases: tuple[str, ...]) -> PhaseWeights:
        """The same six weights in every phase."""
        return cls(tuple(phases), tuple(weights for _ in phases))

    @classmethod
    def from_dict(cls, values: dict, what: str = "weights") -> PhaseWeights:
        """Per-phase weights from {phase: {a1_com: ..., ...}} (a clear ValueError otherwise)."""
        if not isinstance(values, dict) or not values:
            raise ValueError(f"{what}: per-phase weights are an object of phase name -> the six weights")
        return cls(tuple(values), tuple(CostWeights.from_dict(v, f"{what}, phase {p}") for p, v in values.items()))

    @property
    def names(self) -> tuple[str, ...]:
        """The basis every phase shares."""
        return self.weights[0].names

    def as_dict(self) -> dict[str, dict[str, float]]:
        """The six weights of each phase, by phase name."""
        return {p: w.as_dict() for p, w in zip(self.phases, self.weights)}

    def for_phase(self, phase: str) -> CostWeights:
        """The six weights of one phase."""
        if phase not in self.phases:
            raise ValueError(f"PhaseWeights: no weights for phase {phase!r}; they cover {', '.join(self.phases)}")
        return self.weights[self.phases.index(phase)]

    def scaled(self, factors: dict[str, float]) -> PhaseWeights:
        """A copy with some terms multiplied by the given factors: "term" in every phase, "phase/term" in that one."""
        unknown = sorted({n.split("/")[0] for n in factors if "/" in n} - set(self.phases))
        if unknown:
            raise ValueError(f"PhaseWeights: no phase {', '.join(unknown)}; they cover {', '.join(self.phases)}")
        sets = []
        for phase, weights in zip(self.phases, self.weights):
            mine: dict[str, float] = {}
            for name, factor in factors.items():
                where, _, term = name.rpartition("/")
                if where in ("", phase):
                    mine[term] = mine.get(term, 1.0) * factor
            sets.append(weights.scaled(mine))
        return PhaseWeights(self.phases, tuple(sets))


Weights = CostWeights | PhaseWeights  # what a problem can be weighted with


@dataclass(frozen=True)
class PhysicalWeights:
    """Terms outside the paper's six that keep the motion physical, reported apart."""

    joint_limits: float = 1e5  # quadratic barrier on the joints' ranges (rad)
    velocity_limits: float = 1e4  # quadratic barrier on the joints' admissible speeds (rad/s)
    torque_limits: float = 1e1  # quadratic barrier on the joints' admissible torques (N m)
    friction_cone: float = 1e3  # barrier on the linearised cone (N), mu below
    contact_release: float = 1e-1  # a contact's force (N) and moment (N m) as it lets go
    contact_force: float = 3e-4  # every contact's force (N) and moment (N m): spreads the load
    floor: float = 1e6  # barrier z >= 0 on every heel/toe point not in contact (m)
    friction_mu: float = 0.8

    def __post_init__(self) -> None:
        _check(asdict(self), tuple(f.name for f in fields(self)), "PhysicalWeights")


def weight_columns(values: dict) -> dict[str, float]:
    """Weights as flat columns: a1..a6 for one set ({name: value}), "<phase>/<term>" for per-phase ones."""
    if all(isinstance(v, dict) for v in values.values()):
        return {f"{phase}/{term}": float(v) for phase, terms in values.items() for term, v in terms.items()}
    return {name: float(v) for name, v in values.items()}
