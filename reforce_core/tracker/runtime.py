"""Running a trained tracker: numpy only on the control path (torch only reads the file).

At each control step the tracker computes a bounded joint update from the
observed joints q (rad), measured fingertip forces F (N) and the reference
(q*, F*), and accumulates its own command:

    q_cmd ← clip(q_cmd + Δq, lower, upper),   |Δq| ≤ 0.088 rad (tanh bound).

Input rules (``step``, ``step_batch``):

- A missing force reading is treated as force dropout in training (the
  finger reads 0 N): ``force=None`` means no reading for any finger, and a
  NaN (or None) entry of ``force`` means no reading for that finger.
- Any other non-finite value (±inf anywhere, NaN in q_obs, q_ref or
  force_ref) or a wrong shape raises ``InvalidInput`` and leaves the command
  unchanged.

The single-step path writes into preallocated float32 buffers (views, no
allocation but the returned command) and runs the regrouped dense layers of
``NumpyPolicy`` with the input standardisation folded into the first layer;
it equals the torch model to float32 precision (tests: 1e-5 rad). One
tracker serves one control loop: ``step`` is not thread-safe.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from reforce_core.hand.spec import HandSpec
from reforce_core.tracker.checkpoint import CheckpointError, checkpoint_hand_spec, load_checkpoint
from reforce_core.tracker.config import INPUT_VARIANTS
from reforce_core.tracker.layout import FingerLayout
from reforce_core.tracker.normalization import InputNormalizer
from reforce_core.tracker.numpy_policy import NumpyPolicy

# Layout of the runtime's full feature vector; a variant's unused blocks get zero weights.
# Raw inputs first (q, q_ref, F, F_ref), then F_err right after the forces so one log1p covers all
# three; the joint error q_err last. The blocks named "zeros_*" always hold 0 (inputs of removed
# experiments sat there): they keep every block at the offset, and the vector at the width, the
# shipped model's actions were computed with, because BLAS sums a dot product in an order that
# depends on both, and without them every action would move by float32 rounding.
_FULL_BLOCKS = ("q", "q_ref", "F", "F_ref", "F_err", "zeros_F", "q_err", "zeros_J", "zeros_J2")


class InvalidInput(ValueError):
    """A tracker input is non-finite (beyond a missing force reading) or has the wrong shape."""


class ReForceTracker:
    """The trained ReForce policy for one hand, with its own accumulated joint command.

    Build with ``from_checkpoint``. Single-step API (ROS node): ``reset`` then
    ``step``. Batched, stateless API (evaluation): ``step_batch`` and
    ``predict_update``.
    """

    def __init__(self, hand_spec: HandSpec, normalizer: InputNormalizer, policy: NumpyPolicy, input_variant: str,
                 metadata: dict | None = None):
        self.hand_spec = hand_spec
        self.normalizer = normalizer
        self.input_variant = input_variant
        self.policy = policy  # takes standardised features of ``input_variant``
        self.metadata = dict(metadata or {})
        self.lower = np.asarray(hand_spec.lower, dtype=np.float64)
        self.upper = np.asarray(hand_spec.upper, dtype=np.float64)
        n_j, n_f = hand_spec.n_joints, hand_spec.n_fingers
        self._n_joints, self._n_fingers = n_j, n_f
        widths = {"q": n_j, "q_ref": n_j, "q_err": n_j, "F": n_f, "F_ref": n_f, "F_err": n_f,
                  "zeros_F": n_f, "zeros_J": n_j, "zeros_J2": n_j}
        offsets = np.cumsum([0] + [widths[b] for b in _FULL_BLOCKS])
        self._slices = {b: slice(int(offsets[i]), int(offsets[i + 1])) for i, b in enumerate(_FULL_BLOCKS)}
        self._n_raw = 2 * n_j + 2 * n_f                      # q, q_ref, F, F_ref: what the caller gives
        self._fast_policy = self._full_feature_policy(policy)
        dtype = self._fast_policy.dtype
        self._features = np.zeros(int(offsets[-1]), dtype=dtype)
        sl = self._slices
        x = self._features
        # Views into the feature buffer, so a step does no slicing or lookups.
        self._v_raw = x[:self._n_raw]
        self._v_q, self._v_q_ref, self._v_q_err = x[sl["q"]], x[sl["q_ref"]], x[sl["q_err"]]
        self._v_f, self._v_f_ref, self._v_f_err = x[sl["F"]], x[sl["F_ref"]], x[sl["F_err"]]
        self._v_f_pos = x[sl["F"].start:sl["F_ref"].stop]           # F, F_ref: max(·, 0)
        self._v_f_log = x[sl["F"].start:sl["F_err"].stop]           # F, F_ref, |F_err|: log1p
        self._force_error = np.zeros(n_f, dtype=dtype)
        self._zeros_f2 = np.zeros(2 * n_f, dtype=dtype)
        self._log_scale_inv = dtype.type(1.0 / self.normalizer.force_log_scale_n)
        self._unit_scale = self.normalizer.force_log_scale_n == 1.0
        self._q_cmd: np.ndarray | None = None

    # ------------------------------------------------------------- loading
    @classmethod
    def from_checkpoint(cls, path: Path | str, hand_spec: HandSpec | None = None) -> "ReForceTracker":
        """Load ``path``; with ``hand_spec``, refuse (HandSpecMismatch) a checkpoint made for another hand.

        A corrupt or foreign file raises ``CheckpointError`` (a ValueError).
        """
        return cls.from_payload(load_checkpoint(path), hand_spec=hand_spec, source=str(path))

    @classmethod
    def from_payload(cls, payload: dict, hand_spec: HandSpec | None = None, source: str = "checkpoint"):
        trained_for = checkpoint_hand_spec(payload)
        if hand_spec is not None:
            hand_spec.check_same_hand(trained_for, what=f"tracker checkpoint {source}")
        spec = hand_spec or trained_for
        try:
            model = payload["model_config"]
            variant = payload["input_variant"]
            if variant not in INPUT_VARIANTS:
                raise CheckpointError(f"{source}: unknown input variant {variant!r}")
            layout = FingerLayout(finger_names=tuple(model["finger_names"]),
                                  finger_joint_indices=tuple(tuple(j) for j in model["finger_joint_indices"]),
                                  finger_trunk=tuple(model["finger_trunk"]), n_joints=spec.n_joints)
            state = {k: v.detach().cpu().numpy() for k, v in payload["state_dict"].items()}
            policy = NumpyPolicy.from_state_dict(state, layout, model["max_joint_update_rad"])
            normalizer = InputNormalizer.from_dict(payload["normalization"])
        except (KeyError, TypeError, AttributeError, ValueError) as err:
            if isinstance(err, CheckpointError):
                raise
            raise CheckpointError(f"{source}: malformed tracker checkpoint: {err}") from None
        if policy.input_dim != model["input_dim"]:
            raise CheckpointError(f"{source}: weights take {policy.input_dim} inputs, model config says "
                                  f"{model['input_dim']}")
        metadata = {k: payload.get(k) for k in ("format_version", "package_version", "dataset_summary",
                                                "training_config", "history", "epoch")}
        lead = model.get("reference_lead_frames", 0.0)   # a setting of a removed experiment
        if lead not in (0, 0.0, None):
            raise CheckpointError(f"{source}: trained with reference_lead_frames {lead!r}, a removed experiment "
                                  "(the policy would need the reference taken back); retrain it without")
        return cls(spec, normalizer, policy, variant, metadata)

    def _full_feature_policy(self, policy: NumpyPolicy) -> NumpyPolicy:
        """``policy`` re-expressed on the full raw feature vector ``_FULL_BLOCKS``.

        The variant's standardisation is folded into the first layer; blocks the
        variant does not use get zero rows.
        """
        mean, std = self.normalizer.feature_affine(self.input_variant)
        folded = policy.with_input_standardization(mean, std)
        (_, w_variant, b), = folded.stages[0]
        w_full = np.zeros((self._features_width(), w_variant.shape[1]))
        row = 0
        for block in INPUT_VARIANTS[self.input_variant]:
            sl = self._slices[block]
            width = sl.stop - sl.start
            w_full[sl] = w_variant[row:row + width]
            row += width
        return folded.with_first_stage_weights(w_full, b)

    def _features_width(self) -> int:
        return self._slices[_FULL_BLOCKS[-1]].stop

    # ------------------------------------------------------------ properties
    @property
    def max_joint_update_rad(self) -> float:
        return self.policy.max_joint_update_rad

    @property
    def q_cmd(self) -> np.ndarray | None:
        """The accumulated command (rad), a copy; None before ``reset``."""
        return None if self._q_cmd is None else self._q_cmd.copy()

    def set_command(self, q_cmd) -> None:
        """Replace the accumulated command [J] (rad, clipped to the limits) without resetting the
        reference history: a runtime safety layer (``tracker.force_guard``) that changed the command."""
        q = np.array(q_cmd, dtype=np.float64)
        if q.shape != (self._n_joints,) or not np.all(np.isfinite(q)):
            raise InvalidInput(f"q_cmd must be {self._n_joints} finite joint angles (rad), got shape {q.shape}")
        self._q_cmd = np.clip(q, self.lower, self.upper)

    # ----------------------------------------------------------- single step
    def reset(self, q_cmd_initial) -> None:
        """Start a new episode from the command ``q_cmd_initial`` [J] (rad, clipped to the limits)."""
        q = np.array(q_cmd_initial, dtype=np.float64)
        if q.shape != (self._n_joints,) or not np.all(np.isfinite(q)):
            raise InvalidInput(f"q_cmd_initial must be {self._n_joints} finite joint angles (rad), "
                               f"got shape {q.shape}")
        self._q_cmd = np.clip(q, self.lower, self.upper)

    def step(self, q_obs, force, q_ref, force_ref) -> np.ndarray:
        """One control step: q_obs [J] rad, force [F] N (None/NaN = no reading), q_ref [J], force_ref [F].

        Returns the next command [J] (rad), also kept as the tracker's own.
        Raises InvalidInput (command unchanged) for non-finite or misshapen input.
        """
        if self._q_cmd is None:
            raise RuntimeError("call reset(q_cmd_initial) before step()")
        n_j, n_f = self._n_joints, self._n_fingers
        if (np.shape(q_obs) != (n_j,) or np.shape(q_ref) != (n_j,) or np.shape(force_ref) != (n_f,)
                or (force is not None and np.shape(force) != (n_f,))):
            raise InvalidInput(self._shape_message(q_obs, force, q_ref, force_ref))
        try:
            self._v_q[:] = q_obs
            self._v_q_ref[:] = q_ref
            self._v_f_ref[:] = force_ref
            self._v_f[:] = 0.0 if force is None else force
        except (TypeError, ValueError) as err:
            raise InvalidInput(f"inputs must be numbers: {err}; the command is unchanged") from None
        if not math.isfinite(self._v_raw.sum()):  # cheap test; the slow path looks closer
            f = self._v_f
            f[np.isnan(f)] = 0.0  # a missing reading is dropout: 0 N
            if not np.isfinite(self._v_raw).all():
                raise InvalidInput(self._non_finite_message(q_obs, force, q_ref, force_ref))
        error = self._force_error
        np.subtract(self._v_f_ref, self._v_f, out=error)
        np.abs(error, out=self._v_f_err)
        np.maximum(self._v_f_pos, self._zeros_f2, out=self._v_f_pos)
        if not self._unit_scale:
            self._v_f_log *= self._log_scale_inv
        np.log1p(self._v_f_log, out=self._v_f_log)
        np.copysign(self._v_f_err, error, out=self._v_f_err)      # signed log of F* − F
        np.subtract(self._v_q_ref, self._v_q, out=self._v_q_err)
        q_next = self._fast_policy(self._features)
        q_next += self._q_cmd
        np.maximum(q_next, self.lower, out=q_next)
        np.minimum(q_next, self.upper, out=q_next)
        self._q_cmd = q_next
        return q_next.copy()

    # --------------------------------------------------------------- batched
    def _batch_inputs(self, q_obs, force, q_ref, force_ref):
        n_j, n_f = self._n_joints, self._n_fingers
        try:
            q_obs = np.asarray(q_obs, dtype=np.float64)
            batch = q_obs.shape[:-1] if q_obs.ndim >= 1 else ()
            q_ref = np.asarray(q_ref, dtype=np.float64)
            force_ref = np.asarray(force_ref, dtype=np.float64)
            force = np.zeros(batch + (n_f,)) if force is None else np.array(force, dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise InvalidInput(f"inputs must be numeric arrays: {err}") from None
        for name, arr, width in (("q_obs", q_obs, n_j), ("force", force, n_f), ("q_ref", q_ref, n_j),
                                 ("force_ref", force_ref, n_f)):
            if arr.shape != batch + (width,):
                raise InvalidInput(f"{name} has shape {arr.shape}, expected {batch + (width,)}")
        force = np.where(np.isnan(force), 0.0, force)
        for name, arr in (("q_obs", q_obs), ("force", force), ("q_ref", q_ref), ("force_ref", force_ref)):
            bad = ~np.isfinite(arr)
            if bad.any():
                rows = np.flatnonzero(bad.reshape(-1, arr.shape[-1]).any(axis=-1))
                raise InvalidInput(f"{name} holds non-finite values (rows {rows[:10].tolist()}); "
                                   "nothing was updated")
        return q_obs, force, q_ref, force_ref

    def predict_update(self, q_obs, force, q_ref, force_ref) -> np.ndarray:
        """Δq [..., J] (rad) for inputs with matching leading dims; same input rules as ``step``."""
        q_obs, force, q_ref, force_ref = self._batch_inputs(q_obs, force, q_ref, force_ref)
        sl = self._slices
        x = np.zeros(q_obs.shape[:-1] + self._features.shape, dtype=self._features.dtype)
        x[..., sl["q"]] = q_obs
        x[..., sl["q_ref"]] = q_ref
        x[..., sl["q_err"]] = q_ref - q_obs
        error = force_ref - force
        x[..., sl["F"]] = np.maximum(force, 0.0)
        x[..., sl["F_ref"]] = np.maximum(force_ref, 0.0)
        x[..., sl["F_err"]] = np.abs(error)
        logs = x[..., sl["F"].start:sl["F_err"].stop]
        logs *= self._log_scale_inv
        np.log1p(logs, out=logs)
        x[..., sl["F_err"]] = np.copysign(x[..., sl["F_err"]], error)
        return self._fast_policy(x).astype(np.float64, copy=False)

    def step_batch(self, q_obs, force, q_ref, force_ref, q_cmd) -> np.ndarray:
        """Stateless batched step: clip(q_cmd + Δq, lower, upper), all [B, J] (rad) / [B, F] (N)."""
        q_cmd = np.asarray(q_cmd, dtype=np.float64)
        if q_cmd.shape != np.shape(q_obs) or not np.all(np.isfinite(q_cmd)):
            raise InvalidInput(f"q_cmd must be finite with the shape of q_obs {np.shape(q_obs)}, got {q_cmd.shape}")
        update = self.predict_update(q_obs, force, q_ref, force_ref)
        return np.clip(q_cmd + update, self.lower, self.upper)

    # -------------------------------------------------------------- messages
    def _shape_message(self, q_obs, force, q_ref, force_ref) -> str:
        n_j, n_f = self._n_joints, self._n_fingers
        parts = [f"{name} has shape {np.shape(v)}, expected ({w},)"
                 for name, v, w in (("q_obs", q_obs, n_j), ("force", force, n_f), ("q_ref", q_ref, n_j),
                                    ("force_ref", force_ref, n_f))
                 if not (name == "force" and v is None) and np.shape(v) != (w,)]
        return "; ".join(parts) + "; the command is unchanged"

    def _non_finite_message(self, q_obs, force, q_ref, force_ref) -> str:
        bad = []
        for name, v in (("q_obs", q_obs), ("force", force), ("q_ref", q_ref), ("force_ref", force_ref)):
            if v is None:
                continue
            arr = np.asarray(v, dtype=np.float64)
            invalid = np.isinf(arr) if name == "force" else ~np.isfinite(arr)
            if invalid.any():
                bad.append(f"{name}[{', '.join(str(i) for i in np.flatnonzero(invalid))}]")
        if not bad:
            return "input values beyond the float32 range; the command is unchanged"
        return f"non-finite input {', '.join(bad)}; the command is unchanged"
