"""Replay baseline: execute the joint reference q* directly, with no force feedback."""
from __future__ import annotations

import numpy as np

from reforce_core.controllers.base import Controller, Observation, ObservationBatch, Reference, ReferenceBatch


class ReplayController(Controller):
    """q_cmd = clip(q*): the kinematic retargeting alone (paper §4.1, "replay")."""

    name = "replay"

    def reset(self, q_initial: np.ndarray) -> None:
        pass

    def step(self, observation: Observation, reference: Reference) -> np.ndarray:
        return self.spec.clip(np.asarray(reference.q, dtype=float))

    def get_state(self) -> None:
        return None   # stateless

    def set_state(self, state) -> None:
        pass

    def reset_batch(self, q_initial: np.ndarray) -> None:
        pass

    def step_batch(self, observations: ObservationBatch, references: ReferenceBatch,
                   active: np.ndarray | None = None) -> np.ndarray:
        return self.spec.clip(np.asarray(references.q, dtype=float))
