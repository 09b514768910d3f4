"""Object families and their randomisation.

Sizes are MuJoCo geom sizes in metres (half extents / radii), mass in kg,
friction is the sliding coefficient, contact softness is MuJoCo's solref
time constant (s): the larger it is, the more the object yields under load.
The compliant ``paper_cup`` yields visibly (millimetres) under about 1 N.

``tongs`` (a task object, not in the default generator mix) is articulated:
two arms on a spring hinge with a small item between their tips. Its sizes are
(half depth toward the palm, half arm length along the fingers' direction, half
height) of its open bounding box; the outer arm swings about a vertical hinge
at the arms' back end, pushed open by a preloaded torsion spring, and the hand
must squeeze it shut to pinch the item (``sim.scene`` builds it; the TONGS_*
constants are its fixed proportions).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

OBJECT_FAMILIES = ("cylinder", "box", "sphere", "capsule", "paper_cup")
# Objects of the learned-reference tasks: valid everywhere a family is, but not in the default mix.
TASK_OBJECT_FAMILIES = ("tongs",)
ALL_FAMILIES = OBJECT_FAMILIES + TASK_OBJECT_FAMILIES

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
    "tongs": dict(geom="box", size=((0.020, 0.025), (0.028, 0.034), (0.040, 0.050)), mass=(0.03, 0.05),
                  timeconst=(0.004, 0.008), force_threshold_n=3.0),
}
# Tongs proportions: arm thickness (m), hinge spring stiffness (N·m/rad), damping (N·m·s/rad), the
# spring's rest angle beyond the open stop (rad, the preload), the largest closing angle (rad), the
# item's clearance between the open arms (m; its radius is half the open gap less this) and mass (kg),
# and where it sits along the arms (fraction of the half length from the centre toward the tips).
TONGS_ARM_THICKNESS_M = 0.004
TONGS_SPRING_STIFFNESS_NM_PER_RAD = 0.5
TONGS_SPRING_DAMPING = 0.01
TONGS_SPRING_PRELOAD_RAD = 0.15
TONGS_MAX_CLOSE_RAD = 0.35
TONGS_ITEM_CLEARANCE_M = 0.004
TONGS_ITEM_MASS_KG = 0.006
TONGS_ITEM_ALONG = 0.8
FRICTION_RANGE = (0.6, 1.2)
DAMPRATIO_RANGE = (0.8, 1.2)


def check_family(family: str) -> str:
    if family not in FAMILY_TABLE:
        raise ValueError(f"unknown object family '{family}'; valid families: {', '.join(ALL_FAMILIES)}")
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
    def articulated(self) -> bool:
        """Has moving parts (the tongs' hinged arm and item)."""
        return self.family == "tongs"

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
