"""Training samples for the force tracker: post-hoc targets, action labels, augmentation.

Which arrays feed what
----------------------
An ``EpisodeRecord`` holds ``q_obs`` (measured joints, rad), ``q_cmd``
(commanded joint set-points, rad) and ``force`` (fingertip normal force as the
sensor reports it, N). In the simulator the position actuators sit at q_cmd
while a finger in contact stops at the object surface, so the force-producing
motion lives in q_cmd. Hence ``SampleConfig.label_joints`` (default
``"commanded"``) picks the "demonstration joints" q^demo:

- post-hoc joint target  q*_t = mean_{k=1..K_t} q^demo_{t+k}
- action label           Δq_t = q^demo_{t+1} − q^demo_t
- the policy's state input q_t^obs is always ``q_obs`` (measured).

Label timing (``SampleConfig.label_timing``). The recorder reads q_t^obs and
F_t, *then* the demonstrator answers with q^demo_t, held for one period. The
paper's Δq_t = q^demo_{t+1} − q^demo_t ("next_command", the default) is
therefore the answer to the *next* reading F_{t+1}, which the policy has to
predict; the runtime applies the policy's output at t as the answer to F_t
(q^cmd_t = q^cmd_{t−1} + Δq). ``"response"`` pairs state t with that answer,
Δq_t = q^demo_t − q^demo_{t−1}, the command in force being q^demo_{t−1}
(states t = 1 … T−2).

Forces: the measured input F_t is ``force`` (the sensor reading, not
``force_true``); the force target F*_t = mean_{k=1..K_t} force_{t+k} over
the same window. K_t = min(H, T−1−t) with H = ``future_horizon_frames``
(paper: 16); the last frame has no future and gives no sample, so an episode
of T frames gives T−1 samples (t = 0 … T−2).

Sample kinds (``SampleConfig.mixture``, default 70 / 20 / 10 %)
----------------------------------------------------------------
- Base: the demonstrated state, targets and label.
- Reference stall: for each force-active finger (F*_{t,i} ≥ 0.1 N) the
  flexion components (``HandSpec.flexion_mask``; other roles are exempt) of
  q*_t are replaced by q*_{max(t−k, 0)}, k uniform in [1, stall_max_lag_frames]
  (plus an optional per-finger offset, ``stall_offset_max_rad``);
  everything else, the label included, is the demonstration's.
- Pose drift: for each low-force finger (F*_{t,i} < 0.1 N), that finger's
  observed joints move toward its lower or upper joint limits (50/50 per
  finger) by a fraction α ~ U(0, drift_max_fraction):
  q̃ = q + α (limit − q); that finger's label becomes
  clip(q^demo_{t+1} − q̃_t, ±5°). Other fingers keep their labels.

A stall (drift) sample is drawn from a state of the episode that is eligible
(at least one force-active flexion finger with t ≥ 1; at least one low-force
finger); when the episode has no eligible state it is a Base sample.

Observation perturbations apply to every training sample after the above:
Gaussian joint noise on q_obs (σ = ``joint_noise_std_rad``, default 0.01 rad,
which the paper does not give), Gaussian force noise (σ = 0.1 N) and
per-finger force dropout (p = 0.3): a dropped finger's measured force reads
exactly 0 N, which is how the runtime treats a missing reading. Validation
samples are Base samples of the val split with no perturbation at all
(``augment=False``), so the validation loss measures the clean fit.

Memory: ``SampleStream`` streams episodes from the source and keeps a
fixed-capacity shuffle buffer, so training memory does not grow with the
dataset.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterable, Iterator, Protocol

import numpy as np

from reforce_core.data.demonstrator import EARLY_CONTACT_N, MAX_REGULATION_STEP_RAD
from reforce_core.data.episode import EpisodeRecord
from reforce_core.data.reference import future_window_mean
from reforce_core.hand.spec import HandSpec
from reforce_core.tracker.config import LABEL_TIMING_LAG, SampleConfig

KIND_BASE, KIND_STALL, KIND_DRIFT = 0, 1, 2
SAMPLE_KINDS = ("base", "stall", "drift")

# Per-sample float fields and their width ("J" joints, "F" fingers).
SAMPLE_FIELDS: dict[str, str] = {
    "q_obs": "J",       # observed joints (rad)
    "force": "F",       # measured forces (N)
    "q_star": "J",      # post-hoc joint target (rad)
    "force_star": "F",  # post-hoc force target (N)
    "delta_q": "J",     # action label (rad)
}


class EpisodeSource(Protocol):
    """Anything that streams episodes of one hand (``DatasetReader`` is one)."""

    hand_spec: HandSpec

    def iter_episodes(self, split: str | None = None, shuffle_seed: int | None = None) -> Iterator[EpisodeRecord]:
        ...


class InMemoryEpisodeSource:
    """An ``EpisodeSource`` over a list of records (tests, benchmarks)."""

    def __init__(self, records: Iterable[EpisodeRecord], hand_spec: HandSpec, meta: dict | None = None):
        self.records = list(records)
        self.hand_spec = hand_spec
        self.meta = dict(meta or {})

    def iter_episodes(self, split: str | None = None, shuffle_seed: int | None = None) -> Iterator[EpisodeRecord]:
        chosen = [r for r in self.records if split is None or r.split == split]
        if shuffle_seed is not None:
            order = np.random.default_rng(shuffle_seed).permutation(len(chosen))
            chosen = [chosen[i] for i in order]
        return iter(chosen)

    def summary(self) -> dict:
        counts = {}
        for r in self.records:
            counts[r.split] = counts.get(r.split, 0) + 1
        return {"source": "in-memory", "episodes": len(self.records), "episodes_per_split": counts,
                "steps": int(sum(r.n_steps for r in self.records))}


@dataclass
class SampleBatch:
    """Training samples, row-aligned. Float arrays as in ``SAMPLE_FIELDS``.

    ``kind`` is KIND_BASE / KIND_STALL / KIND_DRIFT; ``frame`` the time index
    t of the demonstration state a row was built from.
    """

    q_obs: np.ndarray
    force: np.ndarray
    q_star: np.ndarray
    force_star: np.ndarray
    delta_q: np.ndarray
    kind: np.ndarray
    frame: np.ndarray

    def __len__(self) -> int:
        return int(self.q_obs.shape[0])

    def take(self, rows) -> "SampleBatch":
        return SampleBatch(**{name: getattr(self, name)[rows] for name in (*SAMPLE_FIELDS, "kind", "frame")})

    @staticmethod
    def concatenate(batches: list["SampleBatch"]) -> "SampleBatch":
        return SampleBatch(**{name: np.concatenate([getattr(b, name) for b in batches])
                              for name in (*SAMPLE_FIELDS, "kind", "frame")})


@dataclass
class EpisodeTargets:
    """Per-state arrays of one episode, t = 0 … T−2 (see the module docstring)."""

    q_obs: np.ndarray        # [N, J] rad
    force: np.ndarray        # [N, F] N
    q_star: np.ndarray       # [N, J] rad
    force_star: np.ndarray   # [N, F] N
    delta_q: np.ndarray      # [N, J] rad
    q_demo_next: np.ndarray  # [N, J] rad, q^demo_{t+1}
    window: np.ndarray       # [N] K_t, frames averaged
    force_gain_step: np.ndarray | None = None  # [N, F] rad/N per control step of the demonstrator's force law

    def __len__(self) -> int:
        return int(self.q_obs.shape[0])


def episode_targets(record: EpisodeRecord, hand_spec: HandSpec, config: SampleConfig) -> EpisodeTargets | None:
    """Post-hoc targets and labels of one episode; None when it has fewer than 2 frames.

    Raises ValueError naming the episode when an array has the wrong shape or
    holds non-finite values.
    """
    q_obs = np.asarray(record.q_obs, dtype=np.float64)
    q_demo = np.asarray(record.q_cmd if config.label_joints == "commanded" else record.q_obs, dtype=np.float64)
    force = np.asarray(record.force, dtype=np.float64)
    n_frames = q_obs.shape[0] if q_obs.ndim == 2 else -1
    label_name = "q_cmd" if config.label_joints == "commanded" else "q_obs"
    for name, arr, width in (("q_obs", q_obs, hand_spec.n_joints), (label_name, q_demo, hand_spec.n_joints),
                             ("force", force, hand_spec.n_fingers)):
        if arr.ndim != 2 or arr.shape != (n_frames, width):
            raise ValueError(f"episode {record.episode_index}: '{name}' has shape {arr.shape}, "
                             f"expected ({n_frames}, {width})")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"episode {record.episode_index}: '{name}' holds non-finite values")
    # The command the label ends on: the next one (q^demo_{t+1}, "next_command") or the one answering
    # this state's reading (q^demo_t, "response"); states t = lag … T−2.
    lag = LABEL_TIMING_LAG[config.label_timing]
    if n_frames < 2 + lag:
        return None
    q_star, window = future_window_mean(q_demo, config.future_horizon_frames)
    force_star, _ = future_window_mean(force, config.future_horizon_frames)
    states = slice(lag, n_frames - 1)
    ends = slice(1, n_frames - lag)          # q^demo_{t+1−lag}
    starts = slice(0, n_frames - 1 - lag)    # q^demo_{t−lag}: the command in force when the label begins
    gain_step = (demonstrator_force_gain_step(record, hand_spec)[states] if config.needs_demonstrator_gains
                 else None)
    return EpisodeTargets(q_obs=q_obs[states], force=force[states], q_star=q_star[lag:], force_star=force_star[lag:],
                          delta_q=q_demo[ends] - q_demo[starts], q_demo_next=q_demo[ends], window=window[lag:],
                          force_gain_step=gain_step)


def demonstration_held(record: EpisodeRecord) -> bool:
    """Whether the demonstration kept its object through the hold (``params["hold_result"]["held"]``);
    True for records without a hold result (recorded human demonstrations)."""
    hold = (record.params or {}).get("hold_result")
    return True if hold is None else bool(hold.get("held", True))


def demonstrator_force_gain_step(record: EpisodeRecord, hand_spec: HandSpec) -> np.ndarray:
    """[T, F] rad per N per control step: how much the force-regulated demonstrator moved a
    finger's flexion joints per newton of force error at frame t (0 before the finger engaged).

    A finger engages at its planned contact time or when its measured force first exceeds
    the generator's EARLY_CONTACT_N, whichever comes first (``ForceRegulatedDemonstrator``).
    Raises ValueError for episodes that were not made by that demonstrator.
    """
    plan = (record.params or {}).get("plan", {})
    fingers = plan.get("fingers", [])
    if plan.get("motion_mode") != "force_regulated" or len(fingers) != hand_spec.n_fingers \
            or any("force_gain_rad_per_ns" not in f or "contact_time_s" not in f for f in fingers):
        raise ValueError(f"episode {record.episode_index}: force-response labels and force-offset samples "
                         "need force-regulated demonstrations (params.plan.motion_mode 'force_regulated' with "
                         "each finger's force_gain_rad_per_ns and contact_time_s); generate the data with "
                         "motion_mode force_regulated or train without them")
    dt = 1.0 / float(record.control_rate_hz)
    force = np.asarray(record.force, dtype=np.float64)
    times = np.arange(force.shape[0]) * dt
    contact_time = np.array([float(f["contact_time_s"]) for f in fingers])
    gain = np.array([float(f["force_gain_rad_per_ns"]) for f in fingers])
    engaged = np.logical_or.accumulate((times[:, None] >= contact_time[None, :]) | (force > EARLY_CONTACT_N), axis=0)
    return np.where(engaged, gain[None, :] * dt, 0.0)


# ----------------------------------------------------------------- augmentation
def apply_reference_stall(batch: SampleBatch, targets: EpisodeTargets, rows: np.ndarray, states: np.ndarray,
                          hand_spec: HandSpec, config: SampleConfig, rng: np.random.Generator) -> None:
    """In place: rows ``rows`` of ``batch`` (built from states ``states``) get a stalled joint reference.

    For each force-active finger (F*_i ≥ threshold) of the state, its flexion
    components of q* take the value q*_{max(t−k, 0)}, k ~ U{1 … stall_max_lag_frames},
    plus, when ``stall_offset_max_rad`` > 0, one offset per finger uniform in ± that value.
    """
    if len(rows) == 0:
        return
    lag = rng.integers(1, config.stall_max_lag_frames + 1, size=len(rows))
    source = np.maximum(states - lag, 0)
    active_finger = targets.force_star[states] >= config.force_active_threshold_n   # [n, F]
    stalled = active_finger[:, hand_spec.joint_finger] & hand_spec.flexion_mask      # [n, J]
    stalled_q_star = targets.q_star[source]
    if config.stall_offset_max_rad > 0:
        finger_offset = rng.uniform(-config.stall_offset_max_rad, config.stall_offset_max_rad,
                                    size=(len(rows), hand_spec.n_fingers))
        stalled_q_star = stalled_q_star + finger_offset[:, hand_spec.joint_finger]
    batch.q_star[rows] = np.where(stalled, stalled_q_star, targets.q_star[states])


def apply_pose_drift(batch: SampleBatch, targets: EpisodeTargets, rows: np.ndarray, states: np.ndarray,
                     hand_spec: HandSpec, config: SampleConfig, rng: np.random.Generator) -> None:
    """In place: low-force fingers of rows ``rows`` drift toward a joint-limit configuration.

    q̃ = q + α (limit − q) on each low-force finger's joints (limit = all lower
    or all upper limits of that finger, α ~ U(0, drift_max_fraction)); their
    labels become clip(q^demo_{t+1} − q̃, ±drift_label_clip_rad).
    """
    if len(rows) == 0:
        return
    n, n_fingers = len(rows), hand_spec.n_fingers
    low_finger = targets.force_star[states] < config.force_active_threshold_n          # [n, F]
    to_upper = rng.random((n, n_fingers)) < 0.5
    fraction = rng.uniform(0.0, config.drift_max_fraction, size=(n, n_fingers))
    finger_of_joint = hand_spec.joint_finger
    drifting = low_finger[:, finger_of_joint]                                          # [n, J]
    limit = np.where(to_upper[:, finger_of_joint], hand_spec.upper, hand_spec.lower)
    q = targets.q_obs[states]
    q_drift = q + fraction[:, finger_of_joint] * (limit - q)
    recovery = np.clip(targets.q_demo_next[states] - q_drift, -config.drift_label_clip_rad, config.drift_label_clip_rad)
    batch.q_obs[rows] = np.where(drifting, q_drift, q)
    batch.delta_q[rows] = np.where(drifting, recovery, targets.delta_q[states])


def flexion_label_shift(hand_spec: HandSpec, per_finger_rad: np.ndarray) -> np.ndarray:
    """[n, F] per-finger label changes (rad) → [n, J]: each finger's value on its flexion joints, 0 elsewhere
    (the demonstrator's force law moves a finger along its flexion joints only)."""
    return np.where(hand_spec.flexion_mask, per_finger_rad[:, hand_spec.joint_finger], 0.0)


def apply_force_offsets(batch: SampleBatch, config: SampleConfig, rng: np.random.Generator,
                        hand_spec: HandSpec, force_gain_step: np.ndarray) -> None:
    """In place: force-offset samples (``SampleConfig.force_offset_prob``).

    Each finger with a nonzero demonstrator gain (``force_gain_step`` [n, F], rad/N per step) reads,
    with probability ``force_offset_prob``, F + δ, δ ~ U(−F, force_offset_max_n) N; its flexion
    labels move by clip(−gain·δ, ±MAX_REGULATION_STEP_RAD), the force law's answer to that reading.
    """
    n, n_fingers = batch.force.shape
    chosen = (rng.random((n, n_fingers)) < config.force_offset_prob) & (force_gain_step > 0)
    reading = batch.force
    offset = rng.uniform(-np.maximum(reading, 0.0), config.force_offset_max_n)
    offset = np.where(chosen, offset, 0.0)
    batch.force += offset
    response = np.clip(-force_gain_step * offset, -MAX_REGULATION_STEP_RAD, MAX_REGULATION_STEP_RAD)
    batch.delta_q += flexion_label_shift(hand_spec, response)


def apply_observation_noise(batch: SampleBatch, config: SampleConfig, rng: np.random.Generator,
                            hand_spec: HandSpec | None = None, force_gain_step: np.ndarray | None = None) -> None:
    """In place: Gaussian joint noise, Gaussian force noise, then per-finger force dropout (reads 0 N).

    With ``force_gain_step`` ([n, F] rad/N per step, rows of ``batch``; needs ``hand_spec``) the force
    noise δ also moves each finger's flexion labels by −gain·δ (``SampleConfig.force_response_labels``).
    """
    n = len(batch)
    if config.joint_noise_std_rad > 0:
        batch.q_obs += rng.normal(0.0, config.joint_noise_std_rad, size=batch.q_obs.shape)
    if config.force_noise_std_n > 0:
        force_noise = rng.normal(0.0, config.force_noise_std_n, size=batch.force.shape)
        batch.force += force_noise
        if force_gain_step is not None:
            batch.delta_q += flexion_label_shift(hand_spec, -force_gain_step * force_noise)
    if config.force_dropout_prob > 0:
        dropped = rng.random((n, batch.force.shape[1])) < config.force_dropout_prob
        batch.force[dropped] = 0.0


def stall_eligible_states(targets: EpisodeTargets, hand_spec: HandSpec, config: SampleConfig) -> np.ndarray:
    """States t ≥ 1 with at least one force-active finger that has a flexion joint."""
    finger_has_flexion = np.zeros(hand_spec.n_fingers, dtype=bool)
    finger_has_flexion[hand_spec.joint_finger[hand_spec.flexion_mask]] = True
    active = (targets.force_star >= config.force_active_threshold_n) & finger_has_flexion
    eligible = active.any(axis=1)
    eligible[0] = False
    return np.flatnonzero(eligible)


def drift_eligible_states(targets: EpisodeTargets, config: SampleConfig) -> np.ndarray:
    """States with at least one low-force finger."""
    return np.flatnonzero((targets.force_star < config.force_active_threshold_n).any(axis=1))


class SampleBuilder:
    """Builds the samples of one episode: Base / stall / drift mixture, then perturbations."""

    def __init__(self, hand_spec: HandSpec, config: SampleConfig):
        self.hand_spec = hand_spec
        self.config = config

    def targets(self, record: EpisodeRecord) -> EpisodeTargets | None:
        return episode_targets(record, self.hand_spec, self.config)

    def build(self, record: EpisodeRecord, rng: np.random.Generator | None, augment: bool = True) -> SampleBatch | None:
        """One sample per state t = 0 … T−2 (kinds by the mixture when ``augment``); None if none
        (also for a demonstration that dropped its object when ``held_demos_only``)."""
        if self.config.held_demos_only and not demonstration_held(record):
            return None
        targets = self.targets(record)
        if targets is None:
            return None
        return self.build_from_targets(targets, rng, augment)

    def build_from_targets(self, targets: EpisodeTargets, rng: np.random.Generator | None,
                           augment: bool = True) -> SampleBatch:
        n = len(targets)
        states = np.arange(n)
        kind = np.zeros(n, dtype=np.int8)
        if augment:
            if rng is None:
                raise ValueError("augmented samples need a random generator")
            kind = rng.choice(len(SAMPLE_KINDS), size=n, p=self.config.mixture).astype(np.int8)
            for kind_id, eligible in ((KIND_STALL, stall_eligible_states(targets, self.hand_spec, self.config)),
                                      (KIND_DRIFT, drift_eligible_states(targets, self.config))):
                chosen = np.flatnonzero(kind == kind_id)
                if len(chosen) == 0:
                    continue
                if len(eligible) == 0:
                    kind[chosen] = KIND_BASE
                else:
                    states[chosen] = eligible[rng.integers(0, len(eligible), size=len(chosen))]
        batch = SampleBatch(q_obs=targets.q_obs[states].copy(), force=targets.force[states].copy(),
                            q_star=targets.q_star[states].copy(), force_star=targets.force_star[states].copy(),
                            delta_q=targets.delta_q[states].copy(), kind=kind, frame=states.astype(np.int32))
        if augment:
            for kind_id, apply in ((KIND_STALL, apply_reference_stall), (KIND_DRIFT, apply_pose_drift)):
                rows = np.flatnonzero(kind == kind_id)
                apply(batch, targets, rows, states[rows], self.hand_spec, self.config, rng)
            gain_step = None if targets.force_gain_step is None else targets.force_gain_step[states]
            if self.config.force_offset_prob > 0:
                apply_force_offsets(batch, self.config, rng, self.hand_spec, gain_step)
            apply_observation_noise(batch, self.config, rng, self.hand_spec,
                                    gain_step if self.config.force_response_labels else None)
        return batch


# -------------------------------------------------------------- streaming buffer
class SampleStream:
    """An endless stream of shuffled training batches with bounded memory.

    Episodes come from ``episode_iterator_factory(pass_index)`` (called again
    when a pass ends, so the stream cycles); ``failed`` records, and records the builder gives no
    samples for, are skipped.
    The buffer fills to ``capacity`` samples (or one pass's worth if the split
    is smaller); each batch draws rows uniformly from it and refills those
    slots with the next samples. Memory: capacity rows plus one episode.
    """

    def __init__(self, episode_iterator_factory: Callable[[int], Iterator[EpisodeRecord]],
                 builder: SampleBuilder, capacity: int, rng: np.random.Generator, augment: bool = True):
        self._factory = episode_iterator_factory
        self._builder = builder
        self._capacity = int(capacity)
        self._rng = rng
        self._augment = augment
        self._pass_index = 0
        self._pass_had_samples = False
        self._episodes = self._factory(0)
        self._pending: SampleBatch | None = None
        self._pending_offset = 0
        hand = builder.hand_spec
        width = {"J": hand.n_joints, "F": hand.n_fingers}
        self._buffer = {name: np.empty((self._capacity, width[w]), dtype=np.float32) for name, w in SAMPLE_FIELDS.items()}
        self._filled = 0
        self.episodes_read = 0
        self._fill()

    def _next_episode_samples(self, allow_new_pass: bool) -> SampleBatch | None:
        while True:
            for record in self._episodes:
                if getattr(record, "failed", False):
                    continue
                samples = self._builder.build(record, self._rng, augment=self._augment)
                self.episodes_read += 1
                if samples is not None and len(samples):
                    self._pass_had_samples = True
                    return samples
            if not allow_new_pass:
                return None
            if not self._pass_had_samples:
                raise ValueError("the episode source gave no usable samples (every episode failed, has "
                                 "fewer than 2 frames, or dropped its object with held_demos_only)")
            self._pass_index += 1
            self._episodes = self._factory(self._pass_index)
            self._pass_had_samples = False

    def _take_pending(self, count: int, allow_new_pass: bool) -> SampleBatch | None:
        """Up to ``count`` next samples (exactly ``count`` when a new pass may start)."""
        parts, have = [], 0
        while have < count:
            if self._pending is None or self._pending_offset >= len(self._pending):
                self._pending = self._next_episode_samples(allow_new_pass)
                self._pending_offset = 0
                if self._pending is None:
                    break
            take = min(count - have, len(self._pending) - self._pending_offset)
            parts.append(self._pending.take(slice(self._pending_offset, self._pending_offset + take)))
            self._pending_offset += take
            have += take
        return SampleBatch.concatenate(parts) if parts else None

    def _write(self, slots: np.ndarray, samples: SampleBatch) -> None:
        for name in SAMPLE_FIELDS:
            self._buffer[name][slots] = getattr(samples, name)

    def _fill(self) -> None:
        samples = self._take_pending(self._capacity, allow_new_pass=False)
        if samples is None:
            raise ValueError("the episode source gave no usable samples (every episode failed or has < 2 frames)")
        self._filled = len(samples)
        self._write(np.arange(self._filled), samples)

    @property
    def buffered_samples(self) -> int:
        return self._filled

    def next_batch(self, batch_size: int) -> dict[str, np.ndarray]:
        """``batch_size`` rows (float32 arrays keyed like ``SAMPLE_FIELDS``); their slots are refilled."""
        if batch_size <= self._filled:
            slots = self._rng.choice(self._filled, size=batch_size, replace=False)
            refill = slots
        else:  # a split smaller than one batch: draw with replacement
            slots = self._rng.integers(0, self._filled, size=batch_size)
            refill = np.unique(slots)
        batch = {name: self._buffer[name][slots] for name in SAMPLE_FIELDS}
        fresh = self._take_pending(len(refill), allow_new_pass=True)
        self._write(refill, fresh)
        return batch


def collect_samples(episodes: Iterable[EpisodeRecord], builder: SampleBuilder, max_samples: int,
                    rng: np.random.Generator | None = None, augment: bool = False) -> SampleBatch | None:
    """Up to ``max_samples`` samples of the episodes in order (validation); None if there are none."""
    parts, have = [], 0
    for record in episodes:
        if getattr(record, "failed", False):
            continue
        samples = builder.build(record, rng, augment=augment)
        if samples is None:
            continue
        parts.append(samples.take(slice(0, max_samples - have)))
        have += len(parts[-1])
        if have >= max_samples:
            break
    return SampleBatch.concatenate(parts) if parts else None
