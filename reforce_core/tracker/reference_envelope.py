"""The reference envelope: a runtime safety layer that keeps the tracker's command near q* (not in the paper).

The learned tracker accumulates its own command. Left alone it can run far from the kinematic
reference q*: it lags q* by up to 0.4 rad while q* sweeps the fingers toward the object, then
catches up at its full update bound and reaches the object with a command 0.05-0.1 rad *past* q*,
which gives contact-onset spikes of 3-8 N against references under 1 N (docs/lab_notes.md,
"Reference envelope"). With nothing to regulate (no force wanted, none measured) it also drifts off
q*, so fingers that the demonstration barely touched with miss their contact.

The envelope acts on the residual r = q_cmd - q* of each finger's flexion joints (rad), after the
policy's update and before the joint limits, per control step:

1. lead: r may grow by at most ``lead_rate_rad`` per step above max(r_prev, 0). Going past the
   reference (to find a contact q* does not reach) stays possible, but slowly, like admittance's
   virtual mass-damper, so a deficit cannot wind the command up before the contact is felt.
2. lag: r may fall by at most ``lag_rate_rad`` per step below min(r_prev, 0), unless the finger's
   force is above its reference by more than ``excess_margin_n`` (then the policy backs off as
   fast as it wants). The command cannot fall far behind a moving q* and rush to catch up.
3. force direction: a finger more than ``deficit_margin_n`` under its reference may not open further
   from q* (its residual may not fall), and one more than ``excess_margin_n`` over it may not close
   further (its residual may not rise): the envelope never lets the command move against the force
   error.
4. free-space leak: while a finger's reference and measured force are both under ``free_space_n``
   (nothing to regulate), its residual decays by the fraction ``free_space_leak`` per step: the
   finger follows q*, as replay would.
5. closing-gain cap (``closing_gain_rad_per_n``, 0 = off): a finger's residual may rise by at most
   that gain times its force deficit max(F* - F, 0) per step, so the policy closes no faster than an
   integral force controller of that gain and not at all once the force has reached F*. The policy
   answers a force error with about twice the demonstrator's gain (``reforce tracker-gain``), which
   on stiff objects and delayed or noisy sensors overshoots F* during the hold; opening is not
   capped (backing off is the safe direction).

A grip margin (``grip_margin``, a fraction) raises the force reference the policy tracks, where it is
above ``free_space_n``, to F* (1 + grip_margin): the usual safety factor of a grasp against slip (a
tracker that follows a marginal demonstration's force exactly drops what the demonstration only
just held). ``ReForceController`` applies it to F* before the policy and the envelope see it.

The policy keeps the whole range of the tracker's update inside the envelope; the envelope only
bounds how fast the command may leave the reference. A missing force reading (NaN) counts as 0 N,
as in the tracker. The shipped checkpoint carries the setting (``runtime_settings``), so that the
evaluation and ``tracker_node`` run the same controller. Units: rad, rad per control step, N.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

from reforce_core.hand.spec import HandSpec


@dataclass(frozen=True)
class ReferenceEnvelopeConfig:
    """lead_rate_rad, lag_rate_rad (rad per control step): how fast a flexion command may move ahead
    of / behind q*; excess_margin_n (N): above F* + this margin a finger may open freely and may not
    close; deficit_margin_n (N): below F* - this margin a finger may not open; free_space_n (N): below
    it (reference and measurement) a finger is in free space; free_space_leak (fraction per step,
    0-1): how fast a free finger's residual returns to q*; grip_margin (fraction): F* above
    free_space_n is tracked as F* (1 + grip_margin); closing_gain_rad_per_n (rad per N per control
    step, 0 = no cap): the largest rise of a flexion residual per newton of force deficit."""

    lead_rate_rad: float = 0.004
    lag_rate_rad: float = 0.004
    excess_margin_n: float = 0.3
    deficit_margin_n: float = 0.05
    free_space_n: float = 0.1
    free_space_leak: float = 0.1
    grip_margin: float = 0.0
    closing_gain_rad_per_n: float = 0.0

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"reference envelope {f.name} must be a finite number >= 0, got {value!r}")
        if self.free_space_leak > 1:
            raise ValueError(f"reference envelope free_space_leak must be in [0, 1], got {self.free_space_leak}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict | None) -> "ReferenceEnvelopeConfig | None":
        if data is None:
            return None
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown reference envelope field(s): {', '.join(sorted(unknown))}; "
                             f"known: {', '.join(sorted(known))}")
        return cls(**{k: float(v) for k, v in data.items()})


class ReferenceEnvelope:
    """``ReferenceEnvelopeConfig`` on batches of commands [B, J] (rad), with the previous residual per row."""

    def __init__(self, config: ReferenceEnvelopeConfig, spec: HandSpec):
        self.config = config
        self.spec = spec
        # [F, J]: the flexion joints of each finger; [J]: a flexion joint of some finger.
        self._flexion_of = np.zeros((spec.n_fingers, spec.n_joints), dtype=bool)
        for finger, joints in enumerate(spec.finger_joint_indices):
            for j in joints:
                self._flexion_of[finger, j] = bool(spec.flexion_mask[j])
        self._flexion = self._flexion_of.any(axis=0)
        self._flexion_of_float = self._flexion_of.astype(np.float64)   # [F, J] for per-joint force sums
        self._residual: np.ndarray | None = None

    def grip_reference(self, force_ref: np.ndarray) -> np.ndarray:
        """F* [..., F] (N) with the grip margin on the fingers whose reference is above ``free_space_n``."""
        force_ref = np.asarray(force_ref, dtype=np.float64)
        if not self.config.grip_margin:
            return force_ref
        return np.where(force_ref > self.config.free_space_n, force_ref * (1.0 + self.config.grip_margin),
                        force_ref)

    def reset(self, batch: int) -> None:
        """Start ``batch`` episodes with a zero residual (the command starts on the reference)."""
        self._residual = np.zeros((int(batch), self.spec.n_joints))

    def get_residual(self) -> np.ndarray | None:
        """The previous residual per row [B, J] (rad), a copy (None before ``reset``)."""
        return None if self._residual is None else self._residual.copy()

    def set_residual(self, residual: np.ndarray) -> None:
        """Restore a residual from ``get_residual`` (the live loop's revise redoes a step from it)."""
        self._residual = np.array(residual, dtype=np.float64)

    def apply(self, q_cmd: np.ndarray, q_ref: np.ndarray, force: np.ndarray, force_ref: np.ndarray,
              rows: np.ndarray | None = None) -> np.ndarray:
        """The enveloped command [B', J] (rad, within the joint limits) for the policy's command ``q_cmd``
        [B', J], the reference q* [B', J] (rad), forces [B', F] (N, NaN = no reading) and F* [B', F] (N, the
        one the policy tracked: after ``grip_reference``);
        ``rows``: which of the ``reset`` rows these are (all when None). Updates those rows' residual."""
        if self._residual is None:
            raise RuntimeError("call reset(batch) before apply()")
        c = self.config
        q_cmd = np.asarray(q_cmd, dtype=np.float64)
        q_ref = np.asarray(q_ref, dtype=np.float64)
        force = np.nan_to_num(np.asarray(force, dtype=np.float64), nan=0.0)
        force_ref = np.asarray(force_ref, dtype=np.float64)
        previous = self._residual if rows is None else self._residual[rows]
        if previous.shape != q_cmd.shape:
            raise ValueError(f"q_cmd has shape {q_cmd.shape}, the envelope holds {previous.shape}")
        residual = q_cmd - q_ref
        flexion = np.broadcast_to(self._flexion, residual.shape)
        ceiling = np.maximum(previous, 0.0) + c.lead_rate_rad
        floor = np.minimum(previous, 0.0) - c.lag_rate_rad
        excess = (force > force_ref + c.excess_margin_n) @ self._flexion_of          # [B', J]
        deficit = (force < force_ref - c.deficit_margin_n) @ self._flexion_of
        limited = np.minimum(residual, ceiling)
        limited = np.where(excess, limited, np.maximum(limited, floor))
        limited = np.where(deficit, np.maximum(limited, previous), limited)         # no opening in a deficit
        limited = np.where(excess, np.minimum(limited, previous), limited)          # no closing in an excess
        if c.closing_gain_rad_per_n:                                                 # closing-gain cap
            deficit_n = np.maximum(force_ref - force, 0.0) @ self._flexion_of_float               # [B', J]
            limited = np.minimum(limited, previous + c.closing_gain_rad_per_n * deficit_n)
        free = ((force_ref < c.free_space_n) & (force < c.free_space_n)) @ self._flexion_of
        limited = np.where(free, (1.0 - c.free_space_leak) * limited, limited)
        out = self.spec.clip(np.where(flexion, q_ref + limited, q_cmd))
        if rows is None:
            self._residual = out - q_ref
        else:
            self._residual[rows] = out - q_ref
        return out
