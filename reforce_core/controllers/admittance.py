"""Admittance baseline controller: the plumbing around ``AdmittanceRule``.

q_cmd_t = clip(q*_t + Δq_t), with Δq_t from the admittance law evaluated on
the fingertip Jacobians at the *measured* joints, then rate-limited so that
|q_cmd_t − q_cmd_{t−1}| ≤ ``max_step_rad`` per joint (default 0.088 rad,
ReForce's bound on its per-step update), then clipped to the joint limits.

``step_batch`` runs the law once on B episodes' stacked state (the Jacobians
still come one episode at a time from Pinocchio); ``step`` is a batch of one.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from reforce_core.controllers.admittance_rule import AdmittanceGains, AdmittanceRule
from reforce_core.controllers.base import Controller, Observation, ObservationBatch, Reference, ReferenceBatch
from reforce_core.hand.spec import HandSpec
from reforce_core.kinematics import HandKinematics
from reforce_core.paths import models_dir
from reforce_core.step_bound import DEFAULT_MAX_STEP_RAD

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
            kinematics = HandKinematics(spec)
        self.kinematics = kinematics
        self.gains = gains if gains is not None else load_default_gains()
        self.max_step_rad = float(max_step_rad)
        self.rule = AdmittanceRule(self.gains, spec.finger_joint_indices, spec.flexion_mask, 1.0 / control_rate_hz)
        self._previous_cmd: np.ndarray | None = None

    def reset(self, q_initial: np.ndarray) -> None:
        self.reset_batch(np.asarray(q_initial, dtype=float)[None, :])

    def step(self, observation: Observation, reference: Reference) -> np.ndarray:
        if self._previous_cmd is None:
            self.reset(observation.q)
        batch = ObservationBatch(np.asarray(observation.q, dtype=float)[None, :],
                                 np.asarray(observation.force, dtype=float)[None, :],
                                 np.array([observation.stamp_s], dtype=float))
        return self.step_batch(batch, ReferenceBatch(np.asarray(reference.q, dtype=float)[None, :],
                                                     np.asarray(reference.force, dtype=float)[None, :]))[0]

    def continue_from(self, q_cmd: np.ndarray) -> None:
        """The step bound's previous command becomes ``q_cmd`` [J] (rad): the next command is at most
        max_step_rad from what was sent. (The law's offset is bounded by its own max_offset_m.)"""
        self._previous_cmd = self.spec.clip(np.asarray(q_cmd, dtype=float)[None, :])

    def get_state(self) -> dict:
        """The admittance rule's integrator state and the previous command (copies)."""
        rule = self.rule
        return {"offset": rule.offset.copy(), "velocity": rule.velocity.copy(),
                "previous_error": rule.previous_error.copy(), "error_rate": rule.error_rate.copy(),
                "previous_cmd": None if self._previous_cmd is None else self._previous_cmd.copy()}

    def set_state(self, state: dict) -> None:
        rule = self.rule
        rule.offset, rule.velocity = state["offset"].copy(), state["velocity"].copy()
        rule.previous_error, rule.error_rate = state["previous_error"].copy(), state["error_rate"].copy()
        rule.batch_shape = rule.offset.shape[:-2]
        self._previous_cmd = None if state["previous_cmd"] is None else state["previous_cmd"].copy()

    def reset_batch(self, q_initial: np.ndarray) -> None:
        q_initial = np.asarray(q_initial, dtype=float)
        if q_initial.ndim != 2 or q_initial.shape[1] != self.spec.n_joints:
            raise ValueError(f"q_initial must be [B, {self.spec.n_joints}], got {q_initial.shape}")
        self.rule.reset((q_initial.shape[0],))
        self._previous_cmd = self.spec.clip(q_initial.copy())

    def step_batch(self, observations: ObservationBatch, references: ReferenceBatch,
                   active: np.ndarray | None = None) -> np.ndarray:
        """q_cmd [B, J] (rad); rows where ``active`` is False are not stepped (they repeat the clipped q)."""
        if self._previous_cmd is None or len(self._previous_cmd) != len(observations):
            raise RuntimeError("call reset_batch with one row per episode before step_batch")
        q_obs = np.asarray(observations.q, dtype=float)
        out = self.spec.clip(q_obs.copy())
        every = active is None or bool(np.all(active))
        rows = None if every else np.flatnonzero(np.asarray(active, dtype=bool))
        if rows is not None and not len(rows):
            return out
        pick = (lambda a: a) if rows is None else (lambda a: a[rows])
        q, previous = pick(q_obs), pick(self._previous_cmd)
        error = pick(np.asarray(references.force, dtype=float)) - pick(np.asarray(observations.force, dtype=float))
        jacobians = np.stack([self.kinematics.fingertip_jacobians(q_b) for q_b in q])
        dq = self.rule.step(error, jacobians, rows)
        target = self.spec.clip(pick(np.asarray(references.q, dtype=float)) + dq)
        step = np.clip(target - previous, -self.max_step_rad, self.max_step_rad)
        q_cmd = self.spec.clip(previous + step)
        if rows is None:
            self._previous_cmd = q_cmd.copy()
            out[:] = q_cmd
        else:
            self._previous_cmd[rows] = q_cmd
            out[rows] = q_cmd
        return out
