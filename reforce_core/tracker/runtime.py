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

Variants with the reference changes (``error_features_history``) also need
the reference d control steps back (d from the checkpoint). ``step`` keeps
it itself (``reset`` clears it; until step d the first reference stands in,
as in training); the batched calls take it as ``q_ref_past``/``force_ref_past``
(``ReferenceHistory`` keeps it for B streams).

A checkpoint trained with ``reference_lead_frames`` L > 0 sees the reference
taken back L steps along its slope over the last d
(``config.policy_reference``); it needs the reference d steps back in the
same way, and ``uses_reference_history`` says so for both.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from reforce_core.hand.spec import HandSpec
from reforce_core.tracker.checkpoint import CheckpointError, checkpoint_hand_spec, load_checkpoint
from reforce_core.tracker.config import INPUT_VARIANTS, policy_reference, uses_reference_history
from reforce_core.tracker.layout import FingerLayout
from reforce_core.tracker.normalization import InputNormalizer
from reforce_core.tracker.numpy_policy import NumpyPolicy

# Layout of the runtime's full feature vector; a variant's unused blocks get zero weights.
# Raw inputs first (q, q_ref, F, F_ref), then F_err and F_ref_change right after the forces so one log1p
# covers all four; the joint blocks that are differences (q_err, q_lead, q_ref_change) last.
_FULL_BLOCKS = ("q", "q_ref", "F", "F_ref", "F_err", "F_ref_change", "q_err", "q_lead", "q_ref_change")


class InvalidInput(ValueError):
    """A tracker input is non-finite (beyond a missing force reading) or has the wrong shape."""


class ReferenceHistory:
    """The last ``frames`` references (q* [..., J] rad, F* [..., F] N) of one stream or of B in lockstep.

    ``past(q_ref, force_ref)`` gives the reference ``frames`` pushes back (the first one pushed until
    there are that many; the given one when none was), as views into the history that stay valid until
    the next ``push``; ``push`` records the current one once the step it fed has succeeded. After the
    first push neither allocates (the single-step path relies on it).
    """

    def __init__(self, frames: int):
        if frames < 1:
            raise ValueError(f"reference history needs at least 1 frame, got {frames}")
        self.frames = int(frames)
        self.reset()

    def reset(self) -> None:
        self._q: np.ndarray | None = None
        self._force: np.ndarray | None = None
        self._pushed = 0

    def past(self, q_ref, force_ref) -> tuple[np.ndarray, np.ndarray]:
        if self._q is None:
            return np.array(q_ref, dtype=np.float64), np.array(force_ref, dtype=np.float64)
        slot = self._pushed % self.frames
        return self._q[slot], self._force[slot]

    def push(self, q_ref, force_ref) -> None:
        if self._q is None or self._q.shape[1:] != np.shape(q_ref) or self._force.shape[1:] != np.shape(force_ref):
            # Every slot starts as the first reference, so until ``frames`` pushes it is the one returned.
            self._q = np.repeat(np.asarray(q_ref, dtype=np.float64)[None], self.frames, axis=0)
            self._force = np.repeat(np.asarray(force_ref, dtype=np.float64)[None], self.frames, axis=0)
            self._pushed = 0
        slot = self._pushed % self.frames
        self._q[slot] = q_ref
        self._force[slot] = force_ref
        self._pushed += 1


class ReForceTracker:
    """The trained ReForce policy for one hand, with its own accumulated joint command.

    Build with ``from_checkpoint``. Single-step API (ROS node): ``reset`` then
    ``step``. Batched, stateless API (evaluation): ``step_batch`` and
    ``predict_update``.
    """

    def __init__(self, hand_spec: HandSpec, normalizer: InputNormalizer, policy: NumpyPolicy, input_variant: str,
                 metadata: dict | None = None, reference_history_frames: int | None = None,
                 reference_lead_frames: float = 0.0):
        self.hand_spec = hand_spec
        self._uses_change_blocks = uses_reference_history(input_variant)
        if not (isinstance(reference_lead_frames, (int, float)) and math.isfinite(reference_lead_frames)
                and reference_lead_frames >= 0):
            raise CheckpointError(f"reference_lead_frames must be a finite number ≥ 0, got {reference_lead_frames!r}")
        if self._uses_change_blocks and reference_lead_frames > 0:
            raise CheckpointError(f"input variant '{input_variant}' takes the reference's change; it cannot also "
                                  "take the reference back (reference_lead_frames > 0)")
        self.reference_lead_frames = float(reference_lead_frames)
        # Whether the caller must give (batched) or the tracker keeps (step) the reference d steps back.
        self.uses_reference_history = self._uses_change_blocks or self.reference_lead_frames > 0
        if self.uses_reference_history and (reference_history_frames is None or reference_history_frames < 1):
            raise CheckpointError(f"input variant '{input_variant}' (reference_lead_frames "
                                  f"{reference_lead_frames:g}) needs reference_history_frames ≥ 1, "
                                  f"got {reference_history_frames!r}")
        self.reference_history_frames = reference_history_frames
        self.normalizer = normalizer
        self.input_variant = input_variant
        self.policy = policy  # takes standardised features of ``input_variant``
        self.metadata = dict(metadata or {})
        self.lower = np.asarray(hand_spec.lower, dtype=np.float64)
        self.upper = np.asarray(hand_spec.upper, dtype=np.float64)
        n_j, n_f = hand_spec.n_joints, hand_spec.n_fingers
        self._n_joints, self._n_fingers = n_j, n_f
        widths = {"q": n_j, "q_ref": n_j, "q_err": n_j, "F": n_f, "F_ref": n_f, "F_err": n_f, "q_lead": n_j,
                  "q_ref_change": n_j, "F_ref_change": n_f}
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
        self._v_q_lead = x[sl["q_lead"]]
        self._v_q_ref_change, self._v_f_ref_change = x[sl["q_ref_change"]], x[sl["F_ref_change"]]
        self._uses_q_lead = "q_lead" in INPUT_VARIANTS[input_variant]
        self._v_f_pos = x[sl["F"].start:sl["F_ref"].stop]           # F, F_ref: max(·, 0)
        self._v_f_log = x[sl["F"].start:sl["F_ref_change"].stop]    # F, F_ref, |F_err|, |F_ref_change|: log1p
        self._force_error = np.zeros(n_f, dtype=dtype)
        self._force_ref_change = np.zeros(n_f, dtype=dtype)
        self._q_ref_slope = np.zeros(n_j, dtype=dtype)
        self._lead_factor = dtype.type(self.reference_lead_frames / (reference_history_frames or 1))
        self._history = ReferenceHistory(reference_history_frames if self.uses_reference_history else 1)
        self._zeros_f2 = np.zeros(2 * n_f, dtype=dtype)
        self._zeros_f = self._zeros_f2[:n_f]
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
        frames = model.get("reference_history_frames")
        lead = model.get("reference_lead_frames", 0.0)   # absent in checkpoints made before it existed
        if (uses_reference_history(variant) or (isinstance(lead, (int, float)) and lead > 0)) and not (
                isinstance(frames, int) and frames >= 1):
            raise CheckpointError(f"{source}: input variant '{variant}' needs model_config.reference_history_frames "
                                  f"(an integer ≥ 1), got {frames!r}")
        try:
            return cls(spec, normalizer, policy, variant, metadata, reference_history_frames=frames,
                       reference_lead_frames=lead)
        except CheckpointError as err:
            raise CheckpointError(f"{source}: {err}") from None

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
        self._history.reset()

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
        if self._uses_change_blocks:
            self._reference_changes()
        elif self.uses_reference_history:
            self._take_reference_back()
        error = self._force_error
        np.subtract(self._v_f_ref, self._v_f, out=error)
        np.abs(error, out=self._v_f_err)
        np.maximum(self._v_f_pos, self._zeros_f2, out=self._v_f_pos)
        if not self._unit_scale:
            self._v_f_log *= self._log_scale_inv
        np.log1p(self._v_f_log, out=self._v_f_log)
        np.copysign(self._v_f_err, error, out=self._v_f_err)      # signed log of F* − F
        if self._uses_change_blocks:
            np.copysign(self._v_f_ref_change, self._force_ref_change, out=self._v_f_ref_change)
        np.subtract(self._v_q_ref, self._v_q, out=self._v_q_err)
        if self._uses_q_lead:
            np.subtract(self._q_cmd, self._v_q, out=self._v_q_lead)
        q_next = self._fast_policy(self._features)
        q_next += self._q_cmd
        np.maximum(q_next, self.lower, out=q_next)
        np.minimum(q_next, self.upper, out=q_next)
        self._q_cmd = q_next
        return q_next.copy()

    def _reference_changes(self) -> None:
        """Fill q* − q*_{t−d} and |F* − F*_{t−d}| (raw, N) from the history, then record this step's
        reference (called once the step's input is known to be valid)."""
        q_past, force_past = self._history.past(self._v_q_ref, self._v_f_ref)
        np.subtract(self._v_q_ref, q_past, out=self._v_q_ref_change)
        np.subtract(self._v_f_ref, force_past, out=self._force_ref_change)
        np.abs(self._force_ref_change, out=self._v_f_ref_change)
        self._history.push(self._v_q_ref, self._v_f_ref)

    def _take_reference_back(self) -> None:
        """Replace the reference in the feature buffer by the one taken back L steps along its slope
        (forces clipped at 0 N), after recording the reference as given in the history."""
        q_past, force_past = self._history.past(self._v_q_ref, self._v_f_ref)
        np.subtract(self._v_q_ref, q_past, out=self._q_ref_slope)
        np.subtract(self._v_f_ref, force_past, out=self._force_ref_change)
        self._history.push(self._v_q_ref, self._v_f_ref)
        self._q_ref_slope *= self._lead_factor
        self._force_ref_change *= self._lead_factor
        self._v_q_ref -= self._q_ref_slope
        self._v_f_ref -= self._force_ref_change
        np.maximum(self._v_f_ref, self._zeros_f, out=self._v_f_ref)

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

    def predict_update(self, q_obs, force, q_ref, force_ref, q_cmd=None, q_ref_past=None,
                       force_ref_past=None) -> np.ndarray:
        """Δq [..., J] (rad) for inputs with matching leading dims; same input rules as ``step``.
        ``q_cmd`` [..., J] (rad): the command in force, needed by variants with ``q_lead``;
        ``q_ref_past`` [..., J] (rad) and ``force_ref_past`` [..., F] (N): the reference d steps back,
        needed when ``uses_reference_history`` (reference-change variants, or a lead L > 0)."""
        q_obs, force, q_ref, force_ref = self._batch_inputs(q_obs, force, q_ref, force_ref)
        sl = self._slices
        x = np.empty(q_obs.shape[:-1] + self._features.shape, dtype=self._features.dtype)
        force_ref_change = np.zeros_like(force_ref)
        if self.uses_reference_history:
            if q_ref_past is None or force_ref_past is None:
                raise InvalidInput(f"input variant '{self.input_variant}' needs q_ref_past and force_ref_past, "
                                   f"the reference {self.reference_history_frames} steps back")
            q_ref_past, force_ref_past = (np.asarray(v, dtype=np.float64) for v in (q_ref_past, force_ref_past))
            for name, past, now in (("q_ref_past", q_ref_past, q_ref), ("force_ref_past", force_ref_past, force_ref)):
                if past.shape != now.shape or not np.all(np.isfinite(past)):
                    raise InvalidInput(f"{name} must be finite with shape {now.shape}, got {past.shape}")
        if self._uses_change_blocks:
            x[..., sl["q_ref_change"]] = q_ref - q_ref_past
            force_ref_change = force_ref - force_ref_past
        else:
            x[..., sl["q_ref_change"]] = 0.0
            if self.uses_reference_history:
                q_ref, force_ref = policy_reference(q_ref, force_ref, q_ref_past, force_ref_past,
                                                    self.reference_lead_frames, self.reference_history_frames)
        if self._uses_q_lead:
            if q_cmd is None:
                raise InvalidInput(f"input variant '{self.input_variant}' needs q_cmd, the command in force")
            x[..., sl["q_lead"]] = np.asarray(q_cmd, dtype=np.float64) - q_obs
        else:
            x[..., sl["q_lead"]] = 0.0
        x[..., sl["q"]] = q_obs
        x[..., sl["q_ref"]] = q_ref
        x[..., sl["q_err"]] = q_ref - q_obs
        error = force_ref - force
        x[..., sl["F"]] = np.maximum(force, 0.0)
        x[..., sl["F_ref"]] = np.maximum(force_ref, 0.0)
        x[..., sl["F_err"]] = np.abs(error)
        x[..., sl["F_ref_change"]] = np.abs(force_ref_change)
        logs = x[..., sl["F"].start:sl["F_ref_change"].stop]
        logs *= self._log_scale_inv
        np.log1p(logs, out=logs)
        x[..., sl["F_err"]] = np.copysign(x[..., sl["F_err"]], error)
        x[..., sl["F_ref_change"]] = np.copysign(x[..., sl["F_ref_change"]], force_ref_change)
        return self._fast_policy(x).astype(np.float64, copy=False)

    def step_batch(self, q_obs, force, q_ref, force_ref, q_cmd, q_ref_past=None, force_ref_past=None) -> np.ndarray:
        """Stateless batched step: clip(q_cmd + Δq, lower, upper), all [B, J] (rad) / [B, F] (N);
        the reference d steps back as in ``predict_update``."""
        q_cmd = np.asarray(q_cmd, dtype=np.float64)
        if q_cmd.shape != np.shape(q_obs) or not np.all(np.isfinite(q_cmd)):
            raise InvalidInput(f"q_cmd must be finite with the shape of q_obs {np.shape(q_obs)}, got {q_cmd.shape}")
        update = self.predict_update(q_obs, force, q_ref, force_ref, q_cmd, q_ref_past, force_ref_past)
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


class BatchedReForceTracker:
    """B independent trackers sharing one policy, each with its own command [B, J] (rad)."""

    def __init__(self, tracker: ReForceTracker):
        self.tracker = tracker
        self._q_cmd: np.ndarray | None = None
        self._history = ReferenceHistory(tracker.reference_history_frames or 1)

    @property
    def q_cmd(self) -> np.ndarray | None:
        return None if self._q_cmd is None else self._q_cmd.copy()

    def reset(self, q_cmd_initial) -> None:
        q = np.array(q_cmd_initial, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != self.tracker.hand_spec.n_joints or not np.all(np.isfinite(q)):
            raise InvalidInput(f"q_cmd_initial must be finite [B, {self.tracker.hand_spec.n_joints}], got {q.shape}")
        self._q_cmd = np.clip(q, self.tracker.lower, self.tracker.upper)
        self._history.reset()

    def step(self, q_obs, force, q_ref, force_ref) -> np.ndarray:
        if self._q_cmd is None:
            raise RuntimeError("call reset(q_cmd_initial) before step()")
        past = self._history.past(q_ref, force_ref) if self.tracker.uses_reference_history else (None, None)
        self._q_cmd = self.tracker.step_batch(q_obs, force, q_ref, force_ref, self._q_cmd, *past)
        if self.tracker.uses_reference_history:
            self._history.push(q_ref, force_ref)
        return self._q_cmd.copy()
