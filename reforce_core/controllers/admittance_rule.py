"""The admittance baseline's control law (paper §4.1), as pure maths on arrays.

Per finger i and control step t (period dt, s):

1. force error and force command (N)::

       e_i = F*_i − F_i,     u_i = k_p e_i + k_d ė_i

   ė_i is the finite difference of e_i, low-pass filtered with time constant
   ``derivative_filter_s`` (the tactile reading is noisy; 0 disables the filter).

2. virtual mass–damper–spring along the contact normal n̂_i (unit, base frame)::

       M ẍ_i + B ẋ_i + K (x_i − x_i^ref) = u_i n̂_i

   integrated on the offset Δx_i = x_i − x_i^ref (m, 3-vector) with
   backward (implicit) Euler, which is stable for any M, B, K and dt (an
   explicit step diverges once B·dt/M > 2, e.g. M = 0.05 kg, B = 20 N·s/m at 100 Hz). The reference's own acceleration is not fed in: the
   virtual point rides on the kinematic reference and only its offset has
   dynamics. |Δx_i| is bounded by ``max_offset_m`` (anti wind-up, e.g. a finger
   that can never reach its force).

3. joint correction by damped least squares on the finger's fingertip
   Jacobian J_i [3, D_i] (m/rad)::

       Δq_i = J_iᵀ (J_i J_iᵀ + λ² I₃)⁻¹ Δx_i

Contact normal. The simulator has no contact-normal sensor, so n̂_i is the
direction the fingertip moves when the finger's flexion joints increase
together: n̂_i = normalise(J_i[:, flexion] · 1). A force *deficit* (e > 0)
therefore pushes the fingertip further into the grasp (flexion increases), an
*excess* (e < 0) backs it out.

Units: forces N, gains k_p (1), k_d (s), M (kg), B (N·s/m), K (N/m), λ (m).
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class AdmittanceGains:
    """Gains of the admittance law; see the module docstring for their units."""

    k_p: float = 1.0
    k_d: float = 0.0
    mass_kg: float = 0.05
    damping_ns_per_m: float = 20.0
    stiffness_n_per_m: float = 100.0
    damping_lambda_m: float = 0.01
    max_offset_m: float = 0.03
    derivative_filter_s: float = 0.03

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ValueError(f"admittance gain '{f.name}' must be a finite number, got {value!r}")
        for name in ("k_p", "k_d", "damping_ns_per_m", "stiffness_n_per_m", "derivative_filter_s"):
            if getattr(self, name) < 0:
                raise ValueError(f"admittance gain '{name}' must be ≥ 0, got {getattr(self, name)}")
        for name in ("mass_kg", "damping_lambda_m", "max_offset_m"):
            if getattr(self, name) <= 0:
                raise ValueError(f"admittance gain '{name}' must be > 0, got {getattr(self, name)}")

    def to_dict(self) -> dict:
        return {k: float(v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict) -> "AdmittanceGains":
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown admittance gain(s): {', '.join(sorted(unknown))}; known: {', '.join(sorted(known))}")
        return cls(**{k: float(v) for k, v in data.items()})

    @classmethod
    def load(cls, path: Path | str) -> "AdmittanceGains":
        """Read gains from a JSON file: either the gains dict or a tuning result with a "gains" key."""
        try:
            data = json.loads(Path(path).read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise ValueError(f"cannot read admittance gains {path}: {err}") from None
        return cls.from_dict(data["gains"] if "gains" in data else data)


def force_command(error_n: np.ndarray, error_rate_n_per_s: np.ndarray, gains: AdmittanceGains) -> np.ndarray:
    """u = k_p e + k_d ė (N), elementwise."""
    return gains.k_p * np.asarray(error_n) + gains.k_d * np.asarray(error_rate_n_per_s)


def filtered_rate(error_n: np.ndarray, previous_error_n: np.ndarray, previous_rate: np.ndarray,
                  dt_s: float, filter_s: float) -> np.ndarray:
    """Finite-difference ė (N/s), first-order low-pass with time constant ``filter_s`` (s)."""
    raw = (np.asarray(error_n) - np.asarray(previous_error_n)) / dt_s
    if filter_s <= 0:
        return raw
    alpha = dt_s / (filter_s + dt_s)
    return previous_rate + alpha * (raw - previous_rate)


def integrate_offset(offset_m: np.ndarray, velocity_m_s: np.ndarray, command_n: np.ndarray, normals: np.ndarray,
                     gains: AdmittanceGains, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """One backward-Euler step of M ẍ + B ẋ + K Δx = u n̂ for every finger.

    v' = (v + dt/M (u n̂ − K x)) / (1 + dt B/M + dt² K/M),  x' = x + dt v'.

    offset_m, velocity_m_s, normals: [..., F, 3]; command_n: [..., F]. Returns
    (offset, velocity) after ``dt_s``; |offset| is clipped to ``max_offset_m``
    (the velocity of a clipped finger loses its outward radial part).
    """
    force = command_n[..., None] * normals
    m, b, k = gains.mass_kg, gains.damping_ns_per_m, gains.stiffness_n_per_m
    velocity = (velocity_m_s + dt_s / m * (force - k * offset_m)) / (1.0 + dt_s * b / m + dt_s**2 * k / m)
    offset = offset_m + dt_s * velocity
    norm = np.linalg.norm(offset, axis=-1, keepdims=True)
    over = norm > gains.max_offset_m
    if np.any(over):
        scale = np.where(over, gains.max_offset_m / np.maximum(norm, 1e-12), 1.0)
        offset = offset * scale
        direction = offset / np.maximum(np.linalg.norm(offset, axis=-1, keepdims=True), 1e-12)
        radial = np.sum(velocity * direction, axis=-1, keepdims=True)
        velocity = np.where(over & (radial > 0), velocity - radial * direction, velocity)
    return offset, velocity


def damped_least_squares(jacobian: np.ndarray, dx_m: np.ndarray, damping_lambda_m: float) -> np.ndarray:
    """Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ Δx for a [3, D] Jacobian (m/rad) and a 3-vector Δx (m); returns [D] rad."""
    jj = jacobian @ jacobian.T + (damping_lambda_m ** 2) * np.eye(jacobian.shape[0])
    return jacobian.T @ np.linalg.solve(jj, dx_m)


def flexion_normal(finger_jacobian: np.ndarray, flexion_columns: np.ndarray) -> np.ndarray:
    """Unit direction (base frame) the fingertip moves when the flexion joints all increase.

    ``finger_jacobian`` [3, D_i]; ``flexion_columns`` [D_i] bool. Zero when the
    finger has no flexion joint or the direction is degenerate.
    """
    direction = finger_jacobian[:, np.asarray(flexion_columns, dtype=bool)].sum(axis=1)
    norm = float(np.linalg.norm(direction))
    return direction / norm if norm > 1e-9 else np.zeros(3)


class AdmittanceRule:
    """The law's state: per-finger offset, velocity and error history, for one hand or a batch.

    ``finger_joint_indices`` and ``flexion_mask`` come from the HandSpec.
    ``reset(batch_shape)`` sizes the state: ``()`` (the default) for one hand,
    ``(B,)`` for B episodes stepped in lockstep; every array then carries
    those leading axes (offset [..., F, 3] m, error [..., F] N, Jacobians
    [..., F, 3, J] m/rad, Δq [..., J] rad). The maths is the same either way.
    """

    def __init__(self, gains: AdmittanceGains, finger_joint_indices: tuple[tuple[int, ...], ...],
                 flexion_mask: np.ndarray, dt_s: float):
        if not dt_s > 0:
            raise ValueError(f"admittance control period must be positive, got {dt_s}")
        self.gains = gains
        self.finger_joint_indices = [np.asarray(j, dtype=int) for j in finger_joint_indices]
        self.flexion_mask = np.asarray(flexion_mask, dtype=bool)
        self.n_joints = len(self.flexion_mask)
        self.n_fingers = len(self.finger_joint_indices)
        self.dt_s = float(dt_s)
        # [F, J] masks: a finger's own joints, and its own flexion joints (columns of the hand Jacobian).
        self._own = np.zeros((self.n_fingers, self.n_joints))
        for f, idx in enumerate(self.finger_joint_indices):
            self._own[f, idx] = 1.0
        self._own_flexion = self._own * self.flexion_mask[None, :]
        self._damping_eye = (self.gains.damping_lambda_m ** 2) * np.eye(3)
        self.reset()

    def reset(self, batch_shape: tuple[int, ...] = ()) -> None:
        """Zero the state for one hand (``()``) or a batch (``(B,)``)."""
        self.batch_shape = tuple(batch_shape)
        self.offset = np.zeros((*self.batch_shape, self.n_fingers, 3))
        self.velocity = np.zeros((*self.batch_shape, self.n_fingers, 3))
        # NaN: no error seen yet (the first step's error rate is then 0).
        self.previous_error = np.full((*self.batch_shape, self.n_fingers), np.nan)
        self.error_rate = np.zeros((*self.batch_shape, self.n_fingers))

    def normals(self, fingertip_jacobians: np.ndarray) -> np.ndarray:
        """Contact normals [..., F, 3] from fingertip Jacobians [..., F, 3, J] (see ``flexion_normal``)."""
        direction = np.einsum("...fij,fj->...fi", fingertip_jacobians, self._own_flexion)
        norm = np.linalg.norm(direction, axis=-1, keepdims=True)
        return np.where(norm > 1e-9, direction / np.maximum(norm, 1e-12), 0.0)

    def joint_correction(self, fingertip_jacobians: np.ndarray, offsets_m: np.ndarray) -> np.ndarray:
        """Σ_i J_iᵀ (J_i J_iᵀ + λ² I)⁻¹ Δx_i over fingers, J_i restricted to finger i's joints; [..., J] rad.

        Same as ``damped_least_squares`` per finger, batched over the fingers (and episodes)."""
        jac = fingertip_jacobians * self._own[:, None, :]                        # [..., F, 3, J]
        jj = jac @ np.swapaxes(jac, -1, -2) + self._damping_eye
        y = np.linalg.solve(jj, offsets_m[..., None])[..., 0]                    # [..., F, 3]
        return np.einsum("...fij,...fi->...j", jac, y)

    def step(self, force_error_n: np.ndarray, fingertip_jacobians: np.ndarray,
             rows: np.ndarray | None = None) -> np.ndarray:
        """Advance one control period; return the joint correction Δq [..., J] (rad).

        force_error_n: e = F* − F, [..., F] (N); fingertip_jacobians: [..., F, 3, J] (m/rad)
        at the measured joints. ``rows`` (batched state only): step just these episodes,
        whose errors and Jacobians are the arguments; the others keep their state.
        """
        error = np.asarray(force_error_n, dtype=float)
        if rows is None:
            offset, velocity, previous, rate = self.offset, self.velocity, self.previous_error, self.error_rate
        else:
            offset, velocity = self.offset[rows], self.velocity[rows]
            previous, rate = self.previous_error[rows], self.error_rate[rows]
        previous = np.where(np.isnan(previous), error, previous)
        rate = filtered_rate(error, previous, rate, self.dt_s, self.gains.derivative_filter_s)
        command = force_command(error, rate, self.gains)
        normals = self.normals(fingertip_jacobians)
        offset, velocity = integrate_offset(offset, velocity, command, normals, self.gains, self.dt_s)
        if rows is None:
            self.offset, self.velocity, self.previous_error, self.error_rate = offset, velocity, error.copy(), rate
        else:
            self.offset[rows], self.velocity[rows] = offset, velocity
            self.previous_error[rows], self.error_rate[rows] = error, rate
        return self.joint_correction(fingertip_jacobians, offset)
