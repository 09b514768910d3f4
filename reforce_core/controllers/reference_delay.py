"""A controller that acts on its reference a fixed number of control steps late (a reference prefilter).

The evaluation's reference is the paper's post-hoc target: at step t, q*_t and F*_t are the means of
the demonstration's next 16 frames, so they run about 8 steps ahead of the demonstration's own
contact, while the force error is measured against the demonstration's force at t. A controller
that tracks F* closely is early by that much. ``DelayedReference`` hands the wrapped controller the
reference it was given ``delay_steps`` steps ago (the first reference until that many steps have
passed), so the same reference stream can be compared at other timings with every controller
unchanged (``reforce eval --reference-delay``; docs/RESULTS.md, "How the E_F lead depends on the
reference's timing"). The observation is never delayed.
"""
from __future__ import annotations

from collections import deque

import numpy as np

from reforce_core.controllers.base import Controller, Observation, ObservationBatch, Reference, ReferenceBatch


def check_delay_steps(delay_steps) -> int:
    """``delay_steps`` as a non-negative int; anything else is refused with the value."""
    if isinstance(delay_steps, bool) or not isinstance(delay_steps, (int, np.integer)) or delay_steps < 0:
        raise ValueError(f"a reference delay is a whole number of control steps >= 0, got {delay_steps!r}")
    return int(delay_steps)


class DelayedReference(Controller):
    """``inner`` driven by the reference of ``delay_steps`` control steps before (see the module docstring)."""

    def __init__(self, inner: Controller, delay_steps: int):
        super().__init__(inner.spec)
        self.inner = inner
        self.delay_steps = check_delay_steps(delay_steps)
        self.name = inner.name
        self._references: deque = deque(maxlen=self.delay_steps + 1)

    def _delayed(self, reference):
        """Queue this step's reference and return the one ``delay_steps`` back (the first while too few)."""
        if not self._references:
            self._references.extend([reference] * self.delay_steps)
        self._references.append(reference)
        return self._references[0]

    def reset(self, q_initial: np.ndarray) -> None:
        self.inner.reset(q_initial)
        self._references.clear()

    def step(self, observation: Observation, reference: Reference) -> np.ndarray:
        queued = Reference(np.array(reference.q, dtype=float), np.array(reference.force, dtype=float))
        return self.inner.step(observation, self._delayed(queued))

    def reset_batch(self, q_initial: np.ndarray) -> None:
        self.inner.reset_batch(q_initial)
        self._references.clear()

    def step_batch(self, observations: ObservationBatch, references: ReferenceBatch,
                   active: np.ndarray | None = None) -> np.ndarray:
        # Copies: a caller may refill its arrays in place for the next step.
        queued = ReferenceBatch(np.array(references.q, dtype=float), np.array(references.force, dtype=float))
        return self.inner.step_batch(observations, self._delayed(queued), active)

    def get_state(self):
        return {"inner": self.inner.get_state(), "references": list(self._references)}

    def set_state(self, state) -> None:
        self.inner.set_state(state["inner"])
        self._references = deque(state["references"], maxlen=self.delay_steps + 1)

    def continue_from(self, q_cmd: np.ndarray) -> None:
        self.inner.continue_from(q_cmd)

    def __repr__(self) -> str:
        return f"DelayedReference({self.inner!r}, delay_steps={self.delay_steps})"
