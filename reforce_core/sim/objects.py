"""Object families and their randomisation.

Sizes are MuJoCo geom sizes in metres (half extents / radii), mass in kg,
friction is the sliding coefficient, contact softness is MuJoCo's solref
time constant (s): the larger it is, the more the object yields under load.
The compliant ``paper_cup`` yields visibly (millimetres) under about 1 N.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

OBJECT_FAMILIES = ("cylinder", "box", "sphere", "capsule", "paper_cup")

# Per family: geom type, size ranges (one (low, high) per MuJoCo size entry),
# mass range (kg), contact time constant range (s), force-safety threshold (N).
FAMILY_TABLE = {
    "cylinder": dict(geom="cylinder", size=((0.022, 0.040), (0.040, 0.060)), mass=(0.03, 0.15),
                     timeconst=(0.004, 0.008), force_threshold_n=3.0),
    "box": dict(geom="box", size=((0.020, 0.035), (0.020, 0.035), (0.040, 0.060)), mass=(0.03, 0.15),
                timeconst=(0.004, 0.008), force_threshold_n=3.0),
    "sphere": dict(geom="sphere", size=((0.025, 0.040),), mass=(0.03, 0.12),
                   timeconst=(0.004, 0.008), force_threshold_n=3.0),
    "capsule": dict(geom="capsule", size=((0.018, 0.030), (0.025, 0.040)), mass=(0.03, 0.12),
                    timeconst=(0.004, 0.008), force_threshold_n=3.0),
    "paper_cup": dict(geom="cylinder", size=((0.030, 0.040), (0.040, 0.055)), mass=(0.008, 0.020),
                      timeconst=(0.03, 0.06), force_threshold_n=1.0),
}
FRICTION_RANGE = (0.6, 1.2)
DAMPRATIO_RANGE = (0.8, 1.2)


def check_family(family: str) -> str:
    if family not in FAMILY_TABLE:
        raise ValueError(f"unknown object family '{family}'; valid families: {', '.join(OBJECT_FAMILIES)}")
    return family


@dataclass(frozen=True)
class ObjectParams:
    """One object instance: shape, inertia and contact parameters.

    ``size`` follows MuJoCo geom conventions: cylinder/capsule (radius, half
    height), box (half x, half y, half z), sphere (radius,). The long axis of
    cylinders, capsules and boxes is vertical in the world.
    """

    family: str
    size: tuple[float, ...]
    mass_kg: float
    friction: float
    contact_timeconst_s: float
    contact_dampratio: float

    def __post_init__(self):
        check_family(self.family)
        expected = len(FAMILY_TABLE[self.family]["size"])
        if len(self.size) != expected or any(s <= 0 for s in self.size):
            raise ValueError(f"object size for '{self.family}' must be {expected} positive values, got {self.size}")
        for label in ("mass_kg", "friction", "contact_timeconst_s", "contact_dampratio"):
            if not getattr(self, label) > 0:
                raise ValueError(f"object {label} must be positive, got {getattr(self, label)}")

    @property
    def geom_type(self) -> str:
        return FAMILY_TABLE[self.family]["geom"]

    @property
    def compliant(self) -> bool:
        return self.family == "paper_cup"

    @property
    def force_threshold_n(self) -> float:
        """Force above which the object deforms or the contact is unsafe (N)."""
        return float(FAMILY_TABLE[self.family]["force_threshold_n"])

    @property
    def radius_toward_palm(self) -> float:
        """Half the object's extent along the palm normal (m)."""
        return float(self.size[0])

    def scaled(self, size_scale: float = 1.0, timeconst_scale: float = 1.0) -> "ObjectParams":
        """A copy with sizes and contact time constant scaled (evaluation perturbations)."""
        return ObjectParams(self.family, tuple(s * size_scale for s in self.size), self.mass_kg, self.friction,
                            self.contact_timeconst_s * timeconst_scale, self.contact_dampratio)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "ObjectParams":
        return cls(data["family"], tuple(data["size"]), data["mass_kg"], data["friction"],
                   data["contact_timeconst_s"], data["contact_dampratio"])


def sample_object(family: str, rng: np.random.Generator) -> ObjectParams:
    """Draw one object instance of ``family``."""
    row = FAMILY_TABLE[check_family(family)]
    size = tuple(float(rng.uniform(lo, hi)) for lo, hi in row["size"])
    return ObjectParams(
        family=family,
        size=size,
        mass_kg=float(rng.uniform(*row["mass"])),
        friction=float(rng.uniform(*FRICTION_RANGE)),
        contact_timeconst_s=float(rng.uniform(*row["timeconst"])),
        contact_dampratio=float(rng.uniform(*DAMPRATIO_RANGE)),
    )
