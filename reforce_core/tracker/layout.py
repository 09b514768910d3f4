"""Finger grouping of the policy, derived from the HandSpec (never hard-coded).

Each finger has a head that outputs its D_i joint updates. Fingers named in
``PolicyConfig.own_trunk_fingers`` (default: the thumb) each have their own
trunk; all other fingers share one trunk named ``SHARED_TRUNK``. Every trunk
sees the full input vector.
"""
from __future__ import annotations

from dataclasses import dataclass

from reforce_core.hand.spec import HandSpec
from reforce_core.tracker.config import INPUT_VARIANTS, PolicyConfig, TrackerConfigError, check_input_variant

SHARED_TRUNK = "shared"


@dataclass(frozen=True)
class FingerLayout:
    """Finger names, their joint indices (joint order) and which trunk feeds each."""

    finger_names: tuple[str, ...]
    finger_joint_indices: tuple[tuple[int, ...], ...]
    finger_trunk: tuple[str, ...]
    n_joints: int

    @property
    def trunk_names(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(self.finger_trunk))

    @property
    def output_order(self) -> list[int]:
        """Joint index of each output row when the heads are concatenated in finger order."""
        return [j for joints in self.finger_joint_indices for j in joints]

    @classmethod
    def from_hand(cls, hand_spec: HandSpec, config: PolicyConfig) -> "FingerLayout":
        unknown = [f for f in config.own_trunk_fingers if f not in hand_spec.finger_names]
        if unknown:
            raise TrackerConfigError(f"own_trunk_fingers: {', '.join(unknown)} not fingers of hand "
                                     f"'{hand_spec.name}' (fingers: {', '.join(hand_spec.finger_names)})")
        if SHARED_TRUNK in hand_spec.finger_names:
            raise TrackerConfigError(f"own_trunk_fingers: a finger may not be named '{SHARED_TRUNK}'")
        trunk = tuple(f if f in config.own_trunk_fingers else SHARED_TRUNK for f in hand_spec.finger_names)
        return cls(finger_names=hand_spec.finger_names, finger_joint_indices=hand_spec.finger_joint_indices,
                   finger_trunk=trunk, n_joints=hand_spec.n_joints)


def input_dim(variant: str, hand_spec: HandSpec) -> int:
    """Width of the policy input for ``variant``: J per joint block, F per force block."""
    width = {"q": hand_spec.n_joints, "q_ref": hand_spec.n_joints, "q_err": hand_spec.n_joints,
             "F": hand_spec.n_fingers, "F_ref": hand_spec.n_fingers, "F_err": hand_spec.n_fingers}
    return sum(width[b] for b in INPUT_VARIANTS[check_input_variant(variant)])
