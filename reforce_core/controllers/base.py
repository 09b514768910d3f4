"""The one controller interface that replay, admittance and ReForce share.

A controller turns what the robot measures (``Observation``) and what it should
do (``Reference``) into a joint command. Units: joint angles in radians, in the
``HandSpec`` joint order; forces in Newtons, one normal force per fingertip in
finger order; time stamps in seconds.

``step`` always returns a command within the hand's joint limits.
``step_batch`` steps B independent episodes in lockstep (leading axis B); the
default loops over per-episode copies made by ``spawn``; learned controllers
override it with one batched model call per control step.
"""
from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from reforce_core.hand.spec import HandSpec


@dataclass(frozen=True)
class Observation:
    """What the robot measures at one control step.

    q: [J] measured joint angles (rad). force: [F] measured fingertip normal
    forces (N). stamp_s: time of the measurement (s).
    """

    q: np.ndarray
    force: np.ndarray
    stamp_s: float = 0.0


@dataclass(frozen=True)
class Reference:
    """What the robot should do: q* [J] (rad) and F* [F] (N)."""

    q: np.ndarray
    force: np.ndarray


@dataclass(frozen=True)
class ObservationBatch:
    """B observations stacked: q [B,J] rad, force [B,F] N, stamp_s [B] s."""

    q: np.ndarray
    force: np.ndarray
    stamp_s: np.ndarray

    @classmethod
    def stack(cls, observations: list[Observation]) -> "ObservationBatch":
        return cls(np.stack([o.q for o in observations]), np.stack([o.force for o in observations]),
                   np.array([o.stamp_s for o in observations], dtype=float))

    def __len__(self) -> int:
        return int(self.q.shape[0])

    def __getitem__(self, b: int) -> Observation:
        return Observation(self.q[b], self.force[b], float(self.stamp_s[b]))


@dataclass(frozen=True)
class ReferenceBatch:
    """B references stacked: q [B,J] rad, force [B,F] N."""

    q: np.ndarray
    force: np.ndarray

    @classmethod
    def stack(cls, references: list[Reference]) -> "ReferenceBatch":
        return cls(np.stack([r.q for r in references]), np.stack([r.force for r in references]))

    def __len__(self) -> int:
        return int(self.q.shape[0])

    def __getitem__(self, b: int) -> Reference:
        return Reference(self.q[b], self.force[b])


class Controller(ABC):
    """Base class: ``reset(q_initial)`` then ``step(observation, reference)`` each control step.

    Subclasses set ``name`` and keep ``self.spec`` (the HandSpec they command).
    """

    name: str = "controller"

    def __init__(self, spec: HandSpec):
        self.spec = spec
        self._batch: list["Controller"] | None = None

    # ------------------------------------------------------------ per episode
    @abstractmethod
    def reset(self, q_initial: np.ndarray) -> None:
        """Start an episode from the measured joint angles ``q_initial`` [J] (rad)."""

    @abstractmethod
    def step(self, observation: Observation, reference: Reference) -> np.ndarray:
        """Return the joint command q_cmd [J] (rad), within the joint limits."""

    def get_state(self):
        """What ``step`` changes, as an opaque value for ``set_state`` (a copy: later steps do not alter it).

        ``LiveLoop.revise`` uses the pair to step again from the same point with a newer reference.
        Controllers that do not provide it raise NotImplementedError."""
        raise NotImplementedError(f"the {self.name} controller cannot save and restore its state")

    def set_state(self, state) -> None:
        """Restore a state from ``get_state``: the next ``step`` continues from there."""
        raise NotImplementedError(f"the {self.name} controller cannot save and restore its state")

    def continue_from(self, q_cmd: np.ndarray) -> None:
        """Told the command [J] (rad) actually sent when a limit after ``step`` (``LiveLoop``'s force cap)
        changed this controller's: a controller that accumulates its own command continues from it
        (anti-windup). The default does nothing (for a controller whose command does not build on its last)."""

    # ----------------------------------------------------------------- batched
    def spawn(self) -> "Controller":
        """An independent copy with the same settings (used by the default ``step_batch``)."""
        return copy.deepcopy(self)

    def reset_batch(self, q_initial: np.ndarray) -> None:
        """Start B episodes in lockstep from ``q_initial`` [B,J] (rad)."""
        q_initial = np.asarray(q_initial, dtype=float)
        self._batch = [self.spawn() for _ in range(q_initial.shape[0])]
        for controller, q0 in zip(self._batch, q_initial):
            controller.reset(q0)

    def step_batch(self, observations: ObservationBatch, references: ReferenceBatch,
                   active: np.ndarray | None = None) -> np.ndarray:
        """Return q_cmd [B,J] (rad) for B episodes; rows where ``active`` is False are
        not stepped (their command repeats the observation's q, clipped)."""
        if self._batch is None or len(self._batch) != len(observations):
            raise RuntimeError("call reset_batch with one row per episode before step_batch")
        out = self.spec.clip(np.asarray(observations.q, dtype=float).copy())
        for b, controller in enumerate(self._batch):
            if active is None or active[b]:
                out[b] = controller.step(observations[b], references[b])
        return out

    def __repr__(self) -> str:
        return f"{type(self).__name__}(hand={self.spec.name!r})"
