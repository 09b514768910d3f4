"""A slow approach where the reference expects contact (not in the paper).

With the ACT reference, most of the tongs' over-force trials are impacts: a finger that was free
10 ms before reads 3-7 N on its first sample in contact, and the first-contact force follows the
finger's closing speed (docs/act.md, "Force cap"). No cap on the measured force can see an impact
coming; the reference can: the force branch predicts F* a chunk ahead, so it says where contact is
expected before the finger gets there.

``ApproachLimiter`` shapes the reference q* the server publishes, per finger and per control step:

- a finger is *expecting contact* when its F* forecast, the largest ensembled F* over the next
  ``preview_steps`` control steps (this one included), reaches ``expect_force_n``, or (session 28) when its
  closure (``HandSpec.finger_closure``: the sum of its flexion joints) in the history source's latest joints
  reaches its ``contact_closure_rad``: contact expected at a configuration, not only at a time. The forecast
  follows the phase, so it is late whenever the finger is ahead of the demonstrations: under a joint offset
  of q* the tongs' ring and pinky met the tongs 20-30 steps before their F* rose, at full servo lag;
- the flexion joints of such a finger may close (rise) by at most ``closing_rate_rad`` per step;
- a flexion joint that the limit has left behind its raw reference keeps the limit until it has
  caught up, so a forecast that drops out cannot release it in one jump;
- opening (falling) is never limited, and every other joint passes unchanged.

It needs nothing but the reference itself (the policy never sees the measured force, and neither
does this), so act_node applies it and every composition behind it gets the same reference.
Units: rad, rad per control step, N, control steps. ``closing_rate_rad = 0`` switches it off; a
``contact_closure_rad`` of 0 (or none given) leaves that finger to its forecast alone.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from reforce_core.hand.spec import HandSpec

# A joint counts as left behind its raw reference when it is more than this below it (rad).
CAUGHT_UP_TOLERANCE_RAD = 1e-9


@dataclass(frozen=True)
class ApproachLimitConfig:
    """closing_rate_rad (rad per control step, 0 = off): the fastest a flexion joint of a finger that
    expects contact may close; expect_force_n (N): the F* forecast at which a finger expects contact;
    preview_steps (control steps, >= 1): how far ahead the forecast looks (at most the chunk's reach);
    contact_closure_rad (rad per finger, in the hand's finger order; empty: none): a finger whose closure (the
    sum of its flexion joints) in the history source's latest joints reaches this expects contact too; 0 for
    a finger: its forecast alone."""

    closing_rate_rad: float = 0.0
    expect_force_n: float = 0.05
    preview_steps: int = 20
    contact_closure_rad: tuple[float, ...] = ()

    def __post_init__(self):
        for name in ("closing_rate_rad", "expect_force_n"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"approach limit {name} must be a finite number >= 0, got {value!r}")
        if isinstance(self.preview_steps, bool) or int(self.preview_steps) != self.preview_steps \
                or self.preview_steps < 1:
            raise ValueError(f"approach limit preview_steps must be an integer >= 1, got {self.preview_steps!r}")
        closures = tuple(self.contact_closure_rad)
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0
                   for v in closures):
            raise ValueError(f"approach limit contact_closure_rad must be finite numbers >= 0 (rad, one per "
                             f"finger; 0 = off), got {self.contact_closure_rad!r}")
        # every finger off is no closure at all: one spelling, so that configs compare equal
        object.__setattr__(self, "contact_closure_rad",
                           tuple(float(v) for v in closures) if any(v > 0 for v in closures) else ())

    @property
    def enabled(self) -> bool:
        return self.closing_rate_rad > 0

    def describe(self, finger_names: tuple[str, ...]) -> str:
        """One line for a startup log, e.g. 'slow approach 0.01 rad/step (0 = off), contact expected at closure
        ring 2.3, pinky 2.3 rad'."""
        text = f"slow approach {self.closing_rate_rad:g} rad/step (0 = off)"
        named = [f"{name} {value:g}" for name, value in zip(finger_names, self.contact_closure_rad) if value > 0]
        if self.enabled and named:
            text += f", contact expected at closure {', '.join(named)} rad"
        return text


class ApproachLimiter:
    """``ApproachLimitConfig`` on one reference stream; ``reset`` between episodes."""

    def __init__(self, config: ApproachLimitConfig, spec: HandSpec):
        self.config = config
        self.spec = spec
        self._flexion = np.asarray(spec.flexion_mask, dtype=bool)        # [J]
        self._joint_finger = spec.joint_finger                            # [J] finger of each joint
        self._previous: np.ndarray | None = None                          # [J] last published q* (rad)
        self._previous_raw: np.ndarray | None = None                      # [J] last raw q* (rad)
        self.limited_steps = 0                                            # steps with some joint held back
        closures = config.contact_closure_rad
        if closures and len(closures) != spec.n_fingers:
            raise ValueError(f"approach limit contact_closure_rad has {len(closures)} values; hand {spec.name} "
                             f"needs one per finger ({', '.join(spec.finger_names)}; 0 = off)")
        # [F] rad: the closure at which a finger expects contact (inf: never by its configuration); None: no
        # finger has one, and the closure is not computed
        self._contact_closure = np.array([v if v > 0 else np.inf for v in closures]) if closures else None

    def reset(self) -> None:
        self._previous = None
        self._previous_raw = None
        self.limited_steps = 0

    @property
    def last_raw_reference(self) -> np.ndarray | None:
        """The raw q* [J] (rad) of the last ``apply`` (None before it), a copy."""
        return None if self._previous_raw is None else self._previous_raw.copy()

    def expecting(self, force_forecast: np.ndarray, q_latest: np.ndarray | None = None) -> np.ndarray:
        """[F] bool: the fingers whose F* forecast [F] (N) reaches ``expect_force_n``, or whose closure in
        ``q_latest`` [J] (rad; None: not used) reaches their ``contact_closure_rad``."""
        expecting = np.asarray(force_forecast, dtype=np.float64) >= self.config.expect_force_n
        if q_latest is not None and self._contact_closure is not None:
            expecting |= self.spec.finger_closure(q_latest) >= self._contact_closure
        return expecting

    def apply(self, q_ref: np.ndarray, force_forecast: np.ndarray, q_latest: np.ndarray | None = None) -> np.ndarray:
        """The published q* [J] (rad) for the raw reference ``q_ref`` [J] (rad, in the joint limits), each
        finger's F* forecast [F] (N) and the history source's latest joints ``q_latest`` [J] (rad; None: the
        forecast alone)."""
        q_ref = np.asarray(q_ref, dtype=np.float64)
        if not self.config.enabled:
            return q_ref.copy()
        if self._previous is None:
            out = q_ref.copy()
        else:
            expecting = self.expecting(force_forecast, q_latest)[self._joint_finger]         # [J]
            behind = self._previous < self._previous_raw - CAUGHT_UP_TOLERANCE_RAD
            limited = self._flexion & (expecting | behind)
            ceiling = self._previous + self.config.closing_rate_rad
            out = np.where(limited, np.minimum(q_ref, ceiling), q_ref)
            if np.any(out < q_ref - CAUGHT_UP_TOLERANCE_RAD):
                self.limited_steps += 1
        out = self.spec.clip(out)
        self._previous = out.copy()
        self._previous_raw = q_ref.copy()
        return out
