"""``ReForceController``: the trained tracker behind the shared controller interface.

``reset(q_initial)`` starts the accumulated command at the measured joints;
``step(observation, reference)`` runs one tracker step
(observation.q [J] rad, observation.force [F] N, reference.q [J] rad,
reference.force [F] N) and returns q_cmd [J] (rad, within the joint limits).
``step_batch`` makes one batched policy call per control step for B episodes.
Input rules (missing force = 0 N, other non-finite input → InvalidInput with
the command unchanged) are those of ``ReForceTracker``.

An optional runtime force guard (``tracker.force_guard``) stops a finger closing while its force is
above its reference by a margin; the checkpoint's ``runtime_settings["force_guard"]`` turns it on,
so the evaluation and ``tracker_node`` (both build this class) run the same controller.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from reforce_core.controllers.base import Controller, Observation, ObservationBatch, Reference, ReferenceBatch
from reforce_core.hand.spec import HandSpec
from reforce_core.tracker.checkpoint import load_checkpoint
from reforce_core.tracker.force_guard import ForceGuard, ForceGuardConfig
from reforce_core.tracker.runtime import ReForceTracker

FROM_CHECKPOINT = "checkpoint"   # force_guard: the checkpoint's runtime setting (the shipped default)


class ReForceController(Controller):
    """Closed-loop force-aware retargeting with a trained ReForce tracker."""

    name = "reforce"

    def __init__(self, tracker: ReForceTracker, spec: HandSpec | None = None,
                 force_guard: ForceGuardConfig | None = None):
        if spec is not None:
            spec.check_same_hand(tracker.hand_spec, what="tracker")
        super().__init__(spec or tracker.hand_spec)
        self.tracker = tracker
        self.force_guard = force_guard
        self._guard = None if force_guard is None else ForceGuard(force_guard, self.spec)
        self._batch_cmd: np.ndarray | None = None

    @classmethod
    def from_checkpoint(cls, path: Path | str, spec: HandSpec | None = None,
                        force_guard: str | dict | None = FROM_CHECKPOINT) -> "ReForceController":
        """Load a tracker checkpoint; refuses (HandSpecMismatch) one made for a hand other than ``spec``.

        ``force_guard``: "checkpoint" (default: the checkpoint's ``runtime_settings``), "off" / None
        (no guard) or a ``ForceGuardConfig`` dict."""
        payload = load_checkpoint(path)
        tracker = ReForceTracker.from_payload(payload, hand_spec=spec, source=str(path))
        if force_guard == FROM_CHECKPOINT:
            guard = ForceGuardConfig.from_dict((payload.get("runtime_settings") or {}).get("force_guard"))
        elif force_guard in (None, "off"):
            guard = None
        elif isinstance(force_guard, dict):
            guard = ForceGuardConfig.from_dict(force_guard)
        else:
            raise ValueError(f"force_guard must be 'checkpoint', 'off' or a dict, got {force_guard!r}")
        return cls(tracker, spec, guard)

    def reset(self, q_initial: np.ndarray) -> None:
        self.tracker.reset(q_initial)

    def step(self, observation: Observation, reference: Reference) -> np.ndarray:
        previous = self.tracker.q_cmd
        q_cmd = self.tracker.step(observation.q, observation.force, reference.q, reference.force)
        if self._guard is None or observation.force is None:
            return q_cmd
        guarded, over = self._guard.apply(q_cmd[None], previous[None], np.asarray(observation.force)[None],
                                          np.asarray(reference.force)[None])
        if over.any():
            self.tracker.set_command(guarded[0])
            return self.tracker.q_cmd
        return q_cmd

    def get_state(self) -> np.ndarray | None:
        """The accumulated command [J] (rad): the tracker's only per-step state (the guard keeps none)."""
        return self.tracker.q_cmd

    def set_state(self, state: np.ndarray | None) -> None:
        if state is not None:
            self.tracker.set_command(state)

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
            if self._guard is not None:
                stepped = self.spec.clip(self._guard.apply(stepped, self._batch_cmd[rows], force,
                                                           force_ref[rows])[0])
            self._batch_cmd[rows] = stepped
            out[rows] = stepped
        return out
