"""Admittance baseline controller: the plumbing around ``AdmittanceRule``.

q_cmd_t = clip(q*_t + Δq_t), with Δq_t from the admittance law evaluated on
the fingertip Jacobians at the *measured* joints, then rate-limited so that
|q_cmd_t − q_cmd_{t−1}| ≤ ``max_step_rad`` per joint (default 0.088 rad,
ReForce's bound on its per-step update), then clipped to the joint limits.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from reforce_core.controllers.admittance_rule import AdmittanceGains, AdmittanceRule
from reforce_core.controllers.base import Controller, Observation, Reference
from reforce_core.hand.spec import HandSpec
from reforce_core.paths import models_dir

DEFAULT_MAX_STEP_RAD = 0.088
DEFAULT_GAINS_FILE = "admittance_gains.json"


def default_gains_path() -> Path:
    """models/admittance_gains.json: the tuned gains shipped with the package."""
    return models_dir() / DEFAULT_GAINS_FILE


def load_default_gains() -> AdmittanceGains:
    """The shipped tuned gains, or the dataclass defaults when the file is absent."""
    path = default_gains_path()
    return AdmittanceGains.load(path) if path.exists() else AdmittanceGains()


class AdmittanceController(Controller):
    """Per-finger force-error admittance on top of the kinematic reference (paper §4.1)."""

    name = "admittance"

    def __init__(self, spec: HandSpec, gains: AdmittanceGains | None = None, control_rate_hz: float = 100.0,
                 max_step_rad: float = DEFAULT_MAX_STEP_RAD, kinematics=None):
        super().__init__(spec)
        if not max_step_rad > 0:
            raise ValueError(f"max_step_rad must be positive, got {max_step_rad}")
        if kinematics is None:
            from reforce_core.kinematics import HandKinematics

            kinematics = HandKinematics(spec)
        self.kinematics = kinematics
        self.gains = gains if gains is not None else load_default_gains()
        self.max_step_rad = float(max_step_rad)
        self.rule = AdmittanceRule(self.gains, spec.finger_joint_indices, spec.flexion_mask, 1.0 / control_rate_hz)
        self._previous_cmd: np.ndarray | None = None

    def spawn(self) -> "AdmittanceController":
        # Share the (read-only) kinematics model; copy only the law's state.
        return AdmittanceController(self.spec, self.gains, 1.0 / self.rule.dt_s, self.max_step_rad, self.kinematics)

    def reset(self, q_initial: np.ndarray) -> None:
        self.rule.reset()
        self._previous_cmd = self.spec.clip(np.asarray(q_initial, dtype=float))

    def step(self, observation: Observation, reference: Reference) -> np.ndarray:
        if self._previous_cmd is None:
            self.reset(observation.q)
        error = np.asarray(reference.force, dtype=float) - np.asarray(observation.force, dtype=float)
        jacobians = self.kinematics.fingertip_jacobians(np.asarray(observation.q, dtype=float))
        dq = self.rule.step(error, jacobians)
        target = self.spec.clip(np.asarray(reference.q, dtype=float) + dq)
        step = np.clip(target - self._previous_cmd, -self.max_step_rad, self.max_step_rad)
        q_cmd = self.spec.clip(self._previous_cmd + step)
        self._previous_cmd = q_cmd
        return q_cmd.copy()
