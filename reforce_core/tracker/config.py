"""Configuration of the ReForce force tracker, one dataclass per component.

Every dataclass validates itself in ``__post_init__``; errors name the field.
Defaults follow the paper's training configuration (appendix "Training
Configuration") where it gives a value; where it does not, the default is
marked "not in the paper".

Units: joint angles and joint updates in rad, forces in N, probabilities and
fractions in [0, 1].
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

from reforce_core.step_bound import DEFAULT_MAX_STEP_RAD

# Policy input layouts, by name (paper, "Simulation Ablation", policy inputs).
# Each names the blocks it concatenates, in order:
#   q      observed joints q_t^obs                     (rad, J)
#   F      measured fingertip forces F_t                (N, F)
#   q_ref  joint reference q_t^*                        (rad, J)
#   F_ref  force reference F_t^*                        (N, F)
#   q_err  joint error q_t^* - q_t^obs                  (rad, J)
#   F_err  force error F_t^* - F_t                      (N, F)
INPUT_VARIANTS: dict[str, tuple[str, ...]] = {
    "state_force_target": ("q", "F", "F_ref"),
    "pose_reference": ("q", "F", "q_ref", "F_ref"),
    "error_features": ("q", "F", "q_ref", "F_ref", "q_err", "F_err"),
}
# The paper's three (its ablation's columns): all there are.
PAPER_INPUT_VARIANTS = tuple(INPUT_VARIANTS)
DEFAULT_INPUT_VARIANT = "error_features"
# SampleConfig fields of removed experiments that checkpoints made before their removal still hold,
# with the value that means "off"; reading such a config drops them (None: any value).
RETIRED_SAMPLE_FIELDS = {"reference_history_frames": None, "reference_lead_frames": 0.0}


LABEL_JOINT_SOURCES = ("commanded", "observed")
# How many steps the label's end command trails q^demo_{t+1}: "next_command" (the paper's Δq_t = q_{t+1} − q_t)
# or "response" (q^demo_t − q^demo_{t−1}, the demonstrator's answer to the state's own reading).
LABEL_TIMING_LAG = {"next_command": 0, "response": 1}
LABEL_TIMINGS = tuple(LABEL_TIMING_LAG)
LR_SCHEDULES = ("constant", "cosine")

# 5 degrees in rad: the recovery-label clip of pose-drift augmentation.
FIVE_DEGREES_RAD = math.radians(5.0)


class TrackerConfigError(ValueError):
    """A tracker configuration value is invalid; the message names the field."""


def _require(condition: bool, field_name: str, message: str) -> None:
    if not condition:
        raise TrackerConfigError(f"{field_name}: {message}")


def check_input_variant(name: str, field_name: str = "input_variant") -> str:
    _require(name in INPUT_VARIANTS, field_name,
             f"unknown input variant '{name}'; valid: {', '.join(INPUT_VARIANTS)}")
    return name


@dataclass
class SampleConfig:
    """How training samples are built from demonstration episodes.

    - ``future_horizon_frames``: post-hoc targets average up to this many
      future frames (paper: 16).
    - ``label_joints``: which joint array gives q_t^* and the action label
      Δq = q_{t+1} − q_t: ``"commanded"`` (EpisodeRecord.q_cmd, default) or
      ``"observed"`` (EpisodeRecord.q_obs). The policy's state input is always
      q_obs.
    - ``label_timing``: ``"next_command"`` (the paper's Δq_t = q^demo_{t+1} −
      q^demo_t) or ``"response"`` (Δq_t = q^demo_t − q^demo_{t−1}, the
      demonstrator's answer to the reading of state t, as the runtime applies
      it; not in the paper). See ``tracker.samples``.
    - ``joint_noise_std_rad``: Gaussian noise on observed joints (rad). The
      paper uses Gaussian joint noise but gives no value; 0.01 rad is ours.
    - ``force_noise_std_n``: Gaussian noise on measured forces (paper: 0.1 N).
    - ``force_dropout_prob``: per-finger probability that a measured force
      reads 0 N (paper: 0.30).
    - ``force_response_labels``: when True, the Gaussian force noise also
      moves the label the way the force-regulated demonstrator would have
      answered that reading: a finger in force regulation with integral gain
      g (rad/(N·s)) whose reading is off by δ (N) gets −g·dt·δ on each of
      its flexion joints' Δq. Unchanged labels (False, the paper's recipe)
      teach the policy to discount force errors, and its force gain comes out
      weaker than the demonstrator's. Needs force-regulated demonstrations
      (``EpisodeRecord.params["plan"]``); dropout labels stay unchanged.
    - ``force_offset_prob``, ``force_offset_max_n``: force-offset samples (not
      in the paper). Each finger in force regulation reads, with this
      probability, F + δ with δ ~ U(−F, force_offset_max_n) (N), and its
      flexion labels get the demonstrator's answer, clip(−g·dt·δ, ±0.02 rad)
      (the demonstrator's per-step bound). The demonstrations track their
      target closely, so without these the policy never sees a force error of
      more than a few tenths of a newton and has to guess how hard to back off
      from a large excess. Needs force-regulated demonstrations.
    - ``held_demos_only``: skip demonstrations that dropped their object
      (``params["hold_result"]["held"]`` false; about 20 % of data/sim_v2).
      After a drop the demonstrator's force law keeps closing the fingers on
      air, and a policy cloned from that squeezes hard when it has not
      dropped the object. Not in the paper.
    - ``force_active_threshold_n``: a finger with F*_i ≥ this is force-active
      (stall-eligible), below it low-force (drift-eligible) (paper: 0.1 N).
    - ``stall_max_lag_frames``: a stalled reference holds q* from k frames
      before, k uniform in [1, this] (not in the paper).
    - ``stall_offset_max_rad``: a stalled finger's flexion components of q*
      are also shifted by one offset per finger, uniform in ± this (rad), a
      stand-in for the constant error kinematic retargeting makes (not in the
      paper; 0 = the paper's pure stall).
    - ``drift_max_fraction``: pose drift moves a finger's observed joints
      toward a joint-limit configuration by a fraction uniform in
      [0, this] (not in the paper).
    - ``drift_label_clip_rad``: recovery labels are clipped to ± this
      (paper: 5°).
    - ``mixture``: fractions of (Base, reference-stall, pose-drift) samples
      (paper's combined mixture: 0.7, 0.2, 0.1).
    """

    future_horizon_frames: int = 16
    label_joints: str = "commanded"
    label_timing: str = "next_command"
    joint_noise_std_rad: float = 0.01
    force_noise_std_n: float = 0.1
    force_dropout_prob: float = 0.3
    force_response_labels: bool = False
    force_offset_prob: float = 0.0
    force_offset_max_n: float = 3.0
    held_demos_only: bool = False
    force_active_threshold_n: float = 0.1
    stall_max_lag_frames: int = 16
    stall_offset_max_rad: float = 0.0
    drift_max_fraction: float = 0.5
    drift_label_clip_rad: float = FIVE_DEGREES_RAD
    mixture: tuple[float, float, float] = (0.7, 0.2, 0.1)

    def __post_init__(self):
        self.mixture = tuple(float(v) for v in self.mixture)
        _require(isinstance(self.future_horizon_frames, int) and self.future_horizon_frames >= 1,
                 "future_horizon_frames", f"must be an integer ≥ 1, got {self.future_horizon_frames!r}")
        _require(self.label_joints in LABEL_JOINT_SOURCES, "label_joints",
                 f"must be one of {', '.join(LABEL_JOINT_SOURCES)}, got {self.label_joints!r}")
        _require(self.label_timing in LABEL_TIMINGS, "label_timing",
                 f"must be one of {', '.join(LABEL_TIMINGS)}, got {self.label_timing!r}")
        for name in ("joint_noise_std_rad", "force_noise_std_n", "force_active_threshold_n", "stall_offset_max_rad"):
            value = getattr(self, name)
            _require(math.isfinite(value) and value >= 0, name, f"must be finite and ≥ 0, got {value!r}")
        _require(0.0 <= self.force_offset_prob <= 1.0, "force_offset_prob",
                 f"must lie in [0, 1], got {self.force_offset_prob!r}")
        _require(math.isfinite(self.force_offset_max_n) and self.force_offset_max_n > 0, "force_offset_max_n",
                 f"must be finite and > 0, got {self.force_offset_max_n!r}")
        _require(0.0 <= self.force_dropout_prob <= 1.0, "force_dropout_prob",
                 f"must lie in [0, 1], got {self.force_dropout_prob!r}")
        _require(isinstance(self.stall_max_lag_frames, int) and self.stall_max_lag_frames >= 1,
                 "stall_max_lag_frames", f"must be an integer ≥ 1, got {self.stall_max_lag_frames!r}")
        _require(0.0 < self.drift_max_fraction <= 1.0, "drift_max_fraction",
                 f"must lie in (0, 1], got {self.drift_max_fraction!r}")
        _require(math.isfinite(self.drift_label_clip_rad) and self.drift_label_clip_rad > 0,
                 "drift_label_clip_rad", f"must be finite and > 0, got {self.drift_label_clip_rad!r}")
        _require(len(self.mixture) == 3, "mixture", "needs three fractions: base, stall, drift")
        _require(all(math.isfinite(v) and v >= 0 for v in self.mixture), "mixture",
                 f"fractions must be finite and ≥ 0, got {self.mixture}")
        _require(abs(sum(self.mixture) - 1.0) < 1e-6, "mixture",
                 f"fractions must sum to 1, got {self.mixture} (sum {sum(self.mixture):.6g})")

    @property
    def needs_demonstrator_gains(self) -> bool:
        """Whether samples need the demonstrator's force-law gains (force-response augmentations)."""
        return self.force_response_labels or self.force_offset_prob > 0


@dataclass
class NormalizationConfig:
    """Input standardisation (paper, appendix "Policy Input Standardization").

    - ``force_log_scale_n``: s_F in log(1 + max(F, 0)/s_F) (paper: 1.0 N).
    - ``min_std``: a statistic's std below this is replaced by 1 so a constant
      input (e.g. a joint that never moved in the data) is centred, not blown up.
    """

    force_log_scale_n: float = 1.0
    min_std: float = 1e-6

    def __post_init__(self):
        _require(math.isfinite(self.force_log_scale_n) and self.force_log_scale_n > 0, "force_log_scale_n",
                 f"must be finite and > 0, got {self.force_log_scale_n!r}")
        _require(math.isfinite(self.min_std) and self.min_std > 0, "min_std",
                 f"must be finite and > 0, got {self.min_std!r}")


@dataclass
class PolicyConfig:
    """The per-finger MLP policy (paper, appendix "Training Configuration").

    - ``input_variant``: one of ``INPUT_VARIANTS`` (default "error_features").
    - ``trunk_widths``: hidden widths of each trunk, ReLU after each (paper: [128, 128]).
    - ``head_widths``: hidden widths of each finger head, ReLU after each (paper: [64]).
    - ``own_trunk_fingers``: fingers with their own trunk; all other fingers
      share one trunk (paper: the thumb has its own).
    - ``max_joint_update_rad``: Δq = max_joint_update_rad · tanh(raw) (paper: 0.088 rad).
    """

    input_variant: str = DEFAULT_INPUT_VARIANT
    trunk_widths: tuple[int, ...] = (128, 128)
    head_widths: tuple[int, ...] = (64,)
    own_trunk_fingers: tuple[str, ...] = ("thumb",)
    max_joint_update_rad: float = DEFAULT_MAX_STEP_RAD

    def __post_init__(self):
        self.trunk_widths = tuple(int(w) for w in self.trunk_widths)
        self.head_widths = tuple(int(w) for w in self.head_widths)
        self.own_trunk_fingers = tuple(self.own_trunk_fingers)
        check_input_variant(self.input_variant)
        _require(len(self.trunk_widths) >= 1 and all(w >= 1 for w in self.trunk_widths), "trunk_widths",
                 f"needs at least one positive width, got {self.trunk_widths}")
        _require(all(w >= 1 for w in self.head_widths), "head_widths",
                 f"widths must be positive, got {self.head_widths}")
        _require(math.isfinite(self.max_joint_update_rad) and self.max_joint_update_rad > 0,
                 "max_joint_update_rad", f"must be finite and > 0, got {self.max_joint_update_rad!r}")


def _section(cls, value, name: str):
    """``value`` as a ``cls``: a dict of its fields (unknown ones refused, naming them) or one already."""
    if not isinstance(value, dict):
        return value
    if cls is SampleConfig:
        value = {k: v for k, v in value.items()
                 if not (k in RETIRED_SAMPLE_FIELDS and RETIRED_SAMPLE_FIELDS[k] in (None, v))}
    unknown = sorted(set(value) - {f.name for f in fields(cls)})
    _require(not unknown, name,
             f"unknown fields {', '.join(unknown)}; valid: {', '.join(f.name for f in fields(cls))}")
    return cls(**value)


@dataclass
class TrainConfig:
    """Behaviour-cloning optimisation (paper: AdamW, lr 1e-3, wd 1e-5, batch 1024, 20 × 500 steps).

    - ``shuffle_buffer_samples``: capacity of the streaming shuffle buffer
      (samples); training memory is bounded by it, not by the dataset size.
    - ``val_max_samples``: validation uses at most this many samples (the
      first ones of the val split, in stored order).
    - ``val_batch_size``: samples per validation forward pass.
    - ``lr_schedule``: ``"constant"`` (the paper's: lr stays ``learning_rate``)
      or ``"cosine"`` (not in the paper): lr falls from ``learning_rate`` to
      0 along half a cosine over all ``epochs × steps_per_epoch`` steps, so
      the last weights are not a noisy iterate. It is a function of the step
      index, so a resumed run continues it exactly; resuming with more
      epochs stretches the rest of it.
    - ``closed_loop_samples``: ``.npz`` files of ``reforce closed-loop-samples``
      (the tracker's own rollouts labelled by the demonstrator, DAgger; see
      ``tracker.closed_loop``; one per DAgger round, aggregated); a
      ``closed_loop_fraction`` of every batch is drawn from their union, the
      rest from the demonstrations. Not in the paper.
    """

    epochs: int = 20
    steps_per_epoch: int = 500
    batch_size: int = 1024
    learning_rate: float = 1e-3
    weight_decay: float = 1e-5
    lr_schedule: str = "constant"
    closed_loop_samples: tuple[str, ...] = ()
    closed_loop_fraction: float = 0.3
    seed: int = 0
    shuffle_buffer_samples: int = 65536
    val_max_samples: int = 65536
    val_batch_size: int = 8192
    samples: SampleConfig = field(default_factory=SampleConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    normalization: NormalizationConfig = field(default_factory=NormalizationConfig)

    def __post_init__(self):
        self.samples = _section(SampleConfig, self.samples, "samples")
        self.policy = _section(PolicyConfig, self.policy, "policy")
        self.normalization = _section(NormalizationConfig, self.normalization, "normalization")
        if self.closed_loop_samples is None:
            self.closed_loop_samples = ()
        elif isinstance(self.closed_loop_samples, (str, Path)):
            self.closed_loop_samples = (str(self.closed_loop_samples),)
        else:
            self.closed_loop_samples = tuple(str(p) for p in self.closed_loop_samples)
        for name in ("epochs", "steps_per_epoch", "batch_size", "shuffle_buffer_samples",
                     "val_max_samples", "val_batch_size"):
            value = getattr(self, name)
            _require(isinstance(value, int) and value >= 1, name, f"must be an integer ≥ 1, got {value!r}")
        _require(isinstance(self.seed, int) and self.seed >= 0, "seed", f"must be an integer ≥ 0, got {self.seed!r}")
        _require(math.isfinite(self.learning_rate) and self.learning_rate > 0, "learning_rate",
                 f"must be finite and > 0, got {self.learning_rate!r}")
        _require(math.isfinite(self.weight_decay) and self.weight_decay >= 0, "weight_decay",
                 f"must be finite and ≥ 0, got {self.weight_decay!r}")
        _require(self.lr_schedule in LR_SCHEDULES, "lr_schedule",
                 f"must be one of {', '.join(LR_SCHEDULES)}, got {self.lr_schedule!r}")
        _require(math.isfinite(self.closed_loop_fraction) and 0.0 <= self.closed_loop_fraction < 1.0,
                 "closed_loop_fraction", f"must lie in [0, 1), got {self.closed_loop_fraction!r}")

    def to_dict(self) -> dict:
        """Plain types only (lists for tuples), so a checkpoint can hold it."""
        def plain(value):
            if isinstance(value, tuple):
                return [plain(v) for v in value]
            if isinstance(value, dict):
                return {k: plain(v) for k, v in value.items()}
            return value
        return plain(asdict(self))

    @classmethod
    def from_dict(cls, data: dict) -> "TrainConfig":
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        _require(not unknown, "train",
                 f"unknown fields {', '.join(sorted(unknown))}; valid: {', '.join(sorted(known))}")
        return cls(**data)

    def learning_rate_at(self, step: int) -> float:
        """The learning rate of optimizer step ``step`` (0-based, counted over all epochs)."""
        if self.lr_schedule == "constant":
            return self.learning_rate
        total = max(self.epochs * self.steps_per_epoch, 1)
        return 0.5 * self.learning_rate * (1.0 + math.cos(math.pi * min(step, total) / total))

    def resume_compatible_dict(self) -> dict:
        """The fields that must not change when a run resumes (all but ``epochs``)."""
        data = self.to_dict()
        data.pop("epochs")
        return data
