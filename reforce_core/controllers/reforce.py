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
The reference envelope (``tracker.reference_envelope``: how fast the command may leave q*, and a
return to q* in free space) is turned on the same way, by ``runtime_settings["reference_envelope"]``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from reforce_core.controllers.base import Controller, Observation, ObservationBatch, Reference, ReferenceBatch
from reforce_core.hand.spec import HandSpec
from reforce_core.tracker.checkpoint import load_checkpoint
from reforce_core.tracker.force_guard import ForceGuard, ForceGuardConfig
from reforce_core.tracker.reference_envelope import ReferenceEnvelope, ReferenceEnvelopeConfig
from reforce_core.tracker.runtime import ReForceTracker
from reforce_core.tracker.runtime_settings import RUNTIME_LAYERS

FROM_CHECKPOINT = "checkpoint"   # force_guard / envelope: the checkpoint's runtime setting (the shipped default)


def _runtime_setting(choice, payload: dict, key: str):
    """The config of runtime layer ``key`` (of ``RUNTIME_LAYERS``): ``choice`` "checkpoint" (the checkpoint's
    ``runtime_settings[key]``), "off" / None (none) or a config dict."""
    config_type = RUNTIME_LAYERS[key]
    if choice == FROM_CHECKPOINT:
        return config_type.from_dict((payload.get("runtime_settings") or {}).get(key))
    if choice in (None, "off"):
        return None
    if isinstance(choice, dict):
        return config_type.from_dict(choice)
    raise ValueError(f"{key} must be 'checkpoint', 'off' or a dict, got {choice!r}")


class ReForceController(Controller):
    """Closed-loop force-aware retargeting with a trained ReForce tracker."""

    name = "reforce"

    def __init__(self, tracker: ReForceTracker, spec: HandSpec | None = None,
                 force_guard: ForceGuardConfig | None = None, envelope: ReferenceEnvelopeConfig | None = None):
        if spec is not None:
            spec.check_same_hand(tracker.hand_spec, what="tracker")
        super().__init__(spec or tracker.hand_spec)
        self.tracker = tracker
        self.force_guard = force_guard
        self._guard = None if force_guard is None else ForceGuard(force_guard, self.spec)
        self.envelope = envelope
        self._envelope = None if envelope is None else ReferenceEnvelope(envelope, self.spec)
        self._batch_cmd: np.ndarray | None = None
        self.layer_changes: list[np.ndarray] | None = None

    def record_layer_changes(self, on: bool = True) -> None:
        """From now on (``on``; off: no more), every ``step_batch`` call appends to ``layer_changes`` a [B, J]
        array (rad): how far the runtime layers (force guard, reference envelope) moved each joint's command
        from the tracker's own, enveloped minus policy (0 in rows that were not stepped). DAgger uses it to
        tell the policy's states from the envelope's (``closed_loop.keep``). Each call starts an empty list."""
        self.layer_changes = [] if on else None

    @classmethod
    def from_checkpoint(cls, path: Path | str, spec: HandSpec | None = None,
                        force_guard: str | dict | None = FROM_CHECKPOINT,
                        envelope: str | dict | None = FROM_CHECKPOINT) -> "ReForceController":
        """Load a tracker checkpoint; refuses (HandSpecMismatch) one made for a hand other than ``spec``.

        ``force_guard`` and ``envelope``: "checkpoint" (default: the checkpoint's ``runtime_settings``),
        "off" / None (none) or a ``ForceGuardConfig`` / ``ReferenceEnvelopeConfig`` dict."""
        payload = load_checkpoint(path)
        tracker = ReForceTracker.from_payload(payload, hand_spec=spec, source=str(path))
        return cls(tracker, spec, _runtime_setting(force_guard, payload, "force_guard"),
                   _runtime_setting(envelope, payload, "reference_envelope"))

    def runtime_settings(self) -> dict:
        """The runtime safety layers this controller runs, keyed as ``RUNTIME_LAYERS`` (JSON-ready; None where
        off)."""
        layers = {"force_guard": self.force_guard, "reference_envelope": self.envelope}
        return {key: None if layers[key] is None else layers[key].to_dict() for key in RUNTIME_LAYERS}

    def reset(self, q_initial: np.ndarray) -> None:
        self.tracker.reset(q_initial)
        if self._envelope is not None:
            self._envelope.reset(1)

    def step(self, observation: Observation, reference: Reference) -> np.ndarray:
        force_ref = reference.force if self._envelope is None else self._envelope.grip_reference(reference.force)
        if self._guard is None and self._envelope is None:
            return self.tracker.step(observation.q, observation.force, reference.q, force_ref)
        previous = self.tracker.q_cmd   # the guard backs off from it; the envelope's step bound starts there
        q_cmd = self.tracker.step(observation.q, observation.force, reference.q, force_ref)
        n_fingers = self.spec.n_fingers
        force = np.full(n_fingers, np.nan) if observation.force is None else np.asarray(observation.force, float)
        force_ref = np.asarray(force_ref, dtype=float)
        changed = q_cmd
        if self._guard is not None and observation.force is not None:
            changed = self._guard.apply(changed[None], previous[None], force[None], force_ref[None])[0][0]
        if self._envelope is not None:
            changed = self._envelope.apply(changed[None], np.asarray(reference.q, dtype=float)[None], force[None],
                                           force_ref[None], previous_command=previous[None],
                                           max_step_rad=self.tracker.max_joint_update_rad,
                                           q_observed=np.asarray(observation.q, dtype=float)[None])[0]
        if not np.array_equal(changed, q_cmd):
            self.tracker.set_command(changed)
            return self.tracker.q_cmd
        return q_cmd

    def continue_from(self, q_cmd: np.ndarray) -> None:
        """The tracker's accumulated command becomes ``q_cmd`` [J] (rad; clipped to the joint limits)."""
        self.tracker.set_command(q_cmd)

    def get_state(self) -> tuple[np.ndarray | None, dict | None]:
        """(accumulated command [J] rad, the envelope's state (``ReferenceEnvelope.get_state``) or None):
        what a step changes (the force guard keeps no state). Copies."""
        return self.tracker.q_cmd, None if self._envelope is None else self._envelope.get_state()

    def set_state(self, state: tuple[np.ndarray | None, dict | None]) -> None:
        command, envelope_state = state
        if command is not None:
            self.tracker.set_command(command)
        if self._envelope is not None and envelope_state is not None:
            self._envelope.set_state(envelope_state)

    def reset_batch(self, q_initial: np.ndarray) -> None:
        q_initial = np.asarray(q_initial, dtype=float)
        if q_initial.ndim != 2 or q_initial.shape[1] != self.spec.n_joints:
            raise ValueError(f"q_initial must be [B, {self.spec.n_joints}], got {q_initial.shape}")
        self._batch_cmd = self.spec.clip(q_initial.copy())
        if self._envelope is not None:
            self._envelope.reset(len(q_initial))

    def step_batch(self, observations: ObservationBatch, references: ReferenceBatch,
                   active: np.ndarray | None = None) -> np.ndarray:
        """q_cmd [B, J] (rad); rows where ``active`` is False are not stepped (they repeat the clipped q)."""
        if self._batch_cmd is None or len(self._batch_cmd) != len(observations):
            raise RuntimeError("call reset_batch with one row per episode before step_batch")
        rows = np.arange(len(observations)) if active is None else np.flatnonzero(np.asarray(active, dtype=bool))
        out = self.spec.clip(np.asarray(observations.q, dtype=float).copy())
        q_ref, force_ref = np.asarray(references.q, dtype=float), np.asarray(references.force, dtype=float)
        if self._envelope is not None:
            force_ref = self._envelope.grip_reference(force_ref)
        if len(rows):
            q_observed, force = (np.asarray(observations.q, dtype=float)[rows],
                                 np.asarray(observations.force, dtype=float)[rows])
            stepped = self.tracker.step_batch(q_observed, force, q_ref[rows], force_ref[rows], self._batch_cmd[rows])
            policy_command = stepped
            if self._guard is not None:
                stepped = self.spec.clip(self._guard.apply(stepped, self._batch_cmd[rows], force,
                                                           force_ref[rows])[0])
            if self._envelope is not None:
                stepped = self._envelope.apply(stepped, q_ref[rows], force, force_ref[rows], rows,
                                               previous_command=self._batch_cmd[rows],
                                               max_step_rad=self.tracker.max_joint_update_rad,
                                               q_observed=q_observed)
            self._batch_cmd[rows] = stepped
            out[rows] = stepped
        if self.layer_changes is not None:
            changed = np.zeros(out.shape)
            if len(rows):
                changed[rows] = stepped - policy_command
            self.layer_changes.append(changed)
        return out
