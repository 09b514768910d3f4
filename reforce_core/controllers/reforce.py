"""``ReForceController``: the trained tracker behind the shared controller interface.

``reset(q_initial)`` starts the accumulated command at the measured joints;
``step(observation, reference)`` runs one tracker step
(observation.q [J] rad, observation.force [F] N, reference.q [J] rad,
reference.force [F] N) and returns q_cmd [J] (rad, within the joint limits).
``step_batch`` makes one batched policy call per control step for B episodes.
Input rules (missing force = 0 N, other non-finite input → InvalidInput with
the command unchanged) are those of ``ReForceTracker``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from reforce_core.controllers.base import Controller, Observation, ObservationBatch, Reference, ReferenceBatch
from reforce_core.hand.spec import HandSpec
from reforce_core.tracker.runtime import ReForceTracker


class ReForceController(Controller):
    """Closed-loop force-aware retargeting with a trained ReForce tracker."""

    name = "reforce"

    def __init__(self, tracker: ReForceTracker, spec: HandSpec | None = None):
        if spec is not None:
            spec.check_same_hand(tracker.hand_spec, what="tracker")
        super().__init__(spec or tracker.hand_spec)
        self.tracker = tracker
        self._batch_cmd: np.ndarray | None = None

    @classmethod
    def from_checkpoint(cls, path: Path | str, spec: HandSpec | None = None) -> "ReForceController":
        """Load a tracker checkpoint; refuses (HandSpecMismatch) one made for a hand other than ``spec``."""
        return cls(ReForceTracker.from_checkpoint(path, hand_spec=spec), spec)

    def reset(self, q_initial: np.ndarray) -> None:
        self.tracker.reset(q_initial)

    def step(self, observation: Observation, reference: Reference) -> np.ndarray:
        return self.tracker.step(observation.q, observation.force, reference.q, reference.force)

    def reset_batch(self, q_initial: np.ndarray) -> None:
        q_initial = np.asarray(q_initial, dtype=float)
        if q_initial.ndim != 2 or q_initial.shape[1] != self.spec.n_joints:
            raise ValueError(f"q_initial must be [B, {self.spec.n_joints}], got {q_initial.shape}")
        self._batch_cmd = self.spec.clip(q_initial.copy())

    def step_batch(self, observations: ObservationBatch, references: ReferenceBatch,
                   active: np.ndarray | None = None) -> np.ndarray:
        """q_cmd [B, J] (rad); rows where ``active`` is False are not stepped (they repeat the clipped q)."""
        if self._batch_cmd is None or len(self._batch_cmd) != len(observations):
            raise RuntimeError("call reset_batch with one row per episode before step_batch")
        rows = np.arange(len(observations)) if active is None else np.flatnonzero(np.asarray(active, dtype=bool))
        out = self.spec.clip(np.asarray(observations.q, dtype=float).copy())
        q_ref, force_ref = np.asarray(references.q, dtype=float), np.asarray(references.force, dtype=float)
        if len(rows):
            force = np.asarray(observations.force, dtype=float)[rows]
            stepped = self.tracker.step_batch(np.asarray(observations.q, dtype=float)[rows], force,
                                              q_ref[rows], force_ref[rows], self._batch_cmd[rows])
            self._batch_cmd[rows] = stepped
            out[rows] = stepped
        return out
