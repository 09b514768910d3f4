"""Force-tracking metrics as the paper defines them (§ "Metrics", eq. force_tracking_error).

Per episode e with T_e steps and D_F fingertips::

    E_F^(e) = 1/(D_F T_e) Σ_t Σ_i |F_{e,t,i} − F^ref_{e,t,i}|        (N)

then averaged *equally* over episodes (not over steps), so long episodes do
not weigh more. Which forces: F is the rollout's fingertip normal force and
F_ref the demonstration's instantaneous force at the same step; both are the
contact solver's force (``force_true``) by default, so that a noisier sensor
(the "sensor" perturbation) changes what the controller sees but not the
yardstick. ``metric_force="measured"`` uses the sensor readings on both sides.

Force-safe success (per episode) requires all of:

- task completion: the object stays in the hand through the hold
  (``data.hold.hold_result`` on the rollout's object and palm poses);
- max_t,i F_{t,i} below the object's threshold (1.0 N paper cup, 3.0 N rigid);
- no severe missing contact: fewer than 3 fingers that never touch
  (contact: force_true > 0.05 N at some step).

Active fingers, two definitions (both per episode, then averaged equally over episodes):

- ``mean_active_fingers``: fingers that touch at some step ("ever touched", 0 … F);
- ``mean_active_fingers_time_avg``: the number of fingers in contact at a step, averaged over
  the episode's steps (the paper's figure: a run where most fingers touch late or briefly
  scores low).

An episode whose simulation diverged is a failure of its own kind: it is
counted (with its seed) and is neither a success nor part of E_F.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from reforce_core.data.hold import hold_from_displacement, hold_window

CONTACT_THRESHOLD_N = 0.05
SEVERE_MISSING_FINGERS = 3


def force_tracking_error(force: np.ndarray, force_ref: np.ndarray) -> float:
    """E_F of one episode: mean |F − F_ref| over steps and fingertips (N). Arrays [T, F]."""
    force, force_ref = np.asarray(force, dtype=float), np.asarray(force_ref, dtype=float)
    if force.shape != force_ref.shape or force.ndim != 2 or force.shape[0] == 0:
        raise ValueError(f"force and force_ref must be equal non-empty [T, F] arrays, got {force.shape} and {force_ref.shape}")
    return float(np.mean(np.abs(force - force_ref)))


def per_finger_error(force: np.ndarray, force_ref: np.ndarray) -> np.ndarray:
    """Mean |F − F_ref| over steps, per fingertip [F] (N)."""
    return np.mean(np.abs(np.asarray(force, dtype=float) - np.asarray(force_ref, dtype=float)), axis=0)


def episode_mean(values) -> float:
    """Equal-weight mean over episodes (each value is one episode's figure); NaN when empty."""
    values = [float(v) for v in values]
    return float(np.mean(values)) if values else float("nan")


def contact_fingers(force_true: np.ndarray, threshold_n: float = CONTACT_THRESHOLD_N) -> np.ndarray:
    """[F] bool: the finger touched at some step (force_true [T, F] > threshold)."""
    return np.any(np.asarray(force_true) > threshold_n, axis=0)


def active_fingers_time_avg(force_true: np.ndarray, threshold_n: float = CONTACT_THRESHOLD_N) -> float:
    """Fingers in contact (force_true [T, F] > threshold, N) per step, averaged over the T steps."""
    force_true = np.asarray(force_true)
    if force_true.ndim != 2 or force_true.shape[0] == 0:
        raise ValueError(f"force_true must be a non-empty [T, F] array, got shape {force_true.shape}")
    return float(np.mean(np.sum(force_true > threshold_n, axis=1)))


def mean_interval(values, level_z: float = 1.96) -> list[float]:
    """[low, high]: the normal-approximation 95 % interval of the mean of per-episode ``values``
    (mean ± 1.96 · sample std / sqrt(n)); [mean, mean] for one value, NaNs for none."""
    values = np.asarray([float(v) for v in values], dtype=float)
    if values.size == 0:
        return [float("nan"), float("nan")]
    mean = float(values.mean())
    if values.size == 1:
        return [mean, mean]
    half = level_z * float(values.std(ddof=1)) / np.sqrt(values.size)
    return [mean - half, mean + half]


def rate_interval(successes: int, trials: int, level_z: float = 1.96) -> list[float]:
    """[low, high]: the Wilson 95 % interval of a rate successes / trials (NaNs when trials is 0)."""
    if trials <= 0:
        return [float("nan"), float("nan")]
    p = successes / trials
    denom = 1.0 + level_z ** 2 / trials
    centre = (p + level_z ** 2 / (2 * trials)) / denom
    half = level_z * np.sqrt(p * (1 - p) / trials + level_z ** 2 / (4 * trials ** 2)) / denom
    return [float(max(0.0, centre - half)), float(min(1.0, centre + half))]


EPISODE_PHASES = ("onset", "hold", "release")   # where an episode first goes over force


def over_force_phase(force_true: np.ndarray, threshold_n: float, timeline_s: dict | None,
                     control_rate_hz: float) -> str | None:
    """Where the force first reaches the threshold (N): "onset" (approach, contact and squeeze, before
    the hold starts at timeline_s["squeeze_end"]), "hold" (until timeline_s["hold_end"]) or "release"
    (after it); None when it never does or no timeline is given."""
    above = np.flatnonzero(np.max(np.asarray(force_true), axis=1) >= threshold_n)
    if above.size == 0 or timeline_s is None:
        return None
    return step_phase(int(above[0]), timeline_s, control_rate_hz)


def step_phase(step: int, timeline_s: dict, control_rate_hz: float) -> str:
    """The phase ("onset", "hold" or "release", as ``over_force_phase``) control step ``step`` falls in."""
    t = step / float(control_rate_hz)
    return "onset" if t < timeline_s["squeeze_end"] else "hold" if t < timeline_s["hold_end"] else "release"


def over_force_at_first_touch(force_true: np.ndarray, threshold_n: float) -> bool:
    """Whether the force first reached the threshold (N) on a finger's first sample in contact: at the first
    control step where some fingertip's true force [T, F] (N) is at or over it, one of those fingers read at
    most ``CONTACT_THRESHOLD_N`` a step before (or it is the episode's first step). Such a finger was free one
    step before and met the object at that force: no feedback on the measured force could have stopped it,
    only a slower approach. False when the force never reaches the threshold."""
    force_true = np.asarray(force_true, dtype=float)
    above = np.flatnonzero(np.max(force_true, axis=1) >= threshold_n)
    if above.size == 0:
        return False
    step = int(above[0])
    return _crossed_from_free(force_true[step - 1] if step else None, force_true[step], threshold_n)


def _crossed_from_free(before: np.ndarray | None, at: np.ndarray, threshold_n: float) -> bool:
    """Whether a finger at or over the threshold (N) in the row ``at`` [F] read at most ``CONTACT_THRESHOLD_N`` in
    the row before it (``before`` [F], None on an episode's first step, which counts as free)."""
    return before is None or bool(np.any(before[at >= threshold_n] <= CONTACT_THRESHOLD_N))


def is_severe_missing_contact(active: np.ndarray, min_missing: int = SEVERE_MISSING_FINGERS) -> bool:
    """≥ ``min_missing`` fingers never in contact."""
    active = np.asarray(active, dtype=bool)
    return int(np.sum(~active)) >= min_missing


CHATTER_REVERSAL_RAD = 0.04   # a command step this large, then one as large the other way, is a reversal


def command_chatter(q_cmd: np.ndarray, force: np.ndarray, spec, reversal_rad: float = CHATTER_REVERSAL_RAD,
                    contact_n: float = CONTACT_THRESHOLD_N) -> tuple[int, int]:
    """Chatter of a rollout's commands in contact (not a paper metric): (finger-ticks where one of the finger's
    flexion commands moved by more than ``reversal_rad`` (rad) and then by more than that the other way on the next
    tick, while the finger touched (force above ``contact_n`` N on either tick), finger-ticks in contact).

    q_cmd [T, J] (rad), force [T, F] (N), spec: the ``HandSpec`` (which joints flex which finger). A controller in
    a period-2 cycle on a contact (open, lose it, close, touch again) scores one per tick of the cycle."""
    q_cmd = np.asarray(q_cmd, dtype=float)
    touching = np.asarray(force, dtype=float) > contact_n                        # [T, F]
    if len(q_cmd) < 3:
        return 0, int(touching.sum())
    step = np.diff(q_cmd, axis=0)                                                # [T-1, J]: tick k -> k+1
    big = np.abs(step) > reversal_rad
    reversed_ = (step[1:] * step[:-1] < 0) & big[1:] & big[:-1]                   # [T-2, J]: at tick k+2
    per_finger = (reversed_ @ spec.flexion_of_finger) > 0                        # [T-2, F]
    in_contact = touching[2:] | touching[1:-1]
    return int((per_finger & in_contact).sum()), int(touching.sum())


def is_over_force(force_true: np.ndarray, threshold_n: float) -> bool:
    """The maximum fingertip force reached the object's threshold (N): not force-safe."""
    return float(np.max(force_true)) >= threshold_n


@dataclass
class EpisodeOutcome:
    """One controller on one scenario. Forces N, slip m."""

    controller: str
    episode_index: int
    object_family: str
    perturbation: str
    seed: int
    n_steps: int
    failed: bool = False
    failure_reason: str = ""
    failed_at_step: int | None = None
    e_f: float | None = None
    per_finger_e_f: list[float] = field(default_factory=list)
    max_force_n: float | None = None
    threshold_n: float | None = None
    over_force: bool = False
    active_fingers: list[bool] = field(default_factory=list)
    active_fingers_time_avg: float | None = None
    over_force_phase: str | None = None
    over_force_at_first_touch: bool = False   # the first crossing was a finger's first sample in contact
    severe_missing: bool = False
    held: bool = False
    object_slip_m: float | None = None
    success: bool = False

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "EpisodeOutcome":
        return cls(**data)


def score_episode(controller: str, episode_index: int, object_family: str, perturbation: str, seed: int,
                  force: np.ndarray, force_ref: np.ndarray, force_true: np.ndarray, threshold_n: float,
                  hold: dict, timeline_s: dict | None = None, control_rate_hz: float = 100.0) -> EpisodeOutcome:
    """Metrics of one finished rollout. force, force_ref, force_true: [T, F] N; hold: ``hold_result``'s dict;
    timeline_s (the episode's phase times, s) places an over-force in its phase."""
    active = contact_fingers(force_true)
    severe = is_severe_missing_contact(active)
    over = is_over_force(force_true, threshold_n)
    held = bool(hold["held"])
    return EpisodeOutcome(
        controller=controller, episode_index=int(episode_index), object_family=object_family,
        perturbation=perturbation, seed=int(seed), n_steps=int(np.asarray(force).shape[0]),
        e_f=force_tracking_error(force, force_ref),
        per_finger_e_f=[float(v) for v in per_finger_error(force, force_ref)],
        max_force_n=float(np.max(force_true)), threshold_n=float(threshold_n), over_force=over,
        active_fingers=[bool(a) for a in active], active_fingers_time_avg=active_fingers_time_avg(force_true),
        over_force_phase=over_force_phase(force_true, threshold_n, timeline_s, control_rate_hz) if over else None,
        over_force_at_first_touch=over_force_at_first_touch(force_true, threshold_n),
        severe_missing=severe, held=held,
        object_slip_m=float(hold["object_slip_m"]), success=held and not over and not severe)


class EpisodeScoreAccumulator:
    """``score_episode``'s metrics of one rollout gathered chunk by chunk of control steps, so that a long
    rollout (offline translation of an hour-long bag) is scored without holding its trajectory.

    It keeps a few numbers per fingertip, the first step at or over the threshold, and the object's
    position relative to the palm at ``watch_steps`` (the steps the hold metric may read: those of the
    episode's timeline) and at the last step seen. Forces N, positions m, rate Hz.
    """

    def __init__(self, n_fingers: int, threshold_n: float, control_rate_hz: float, watch_steps=()):
        self.n_fingers, self.threshold_n, self.control_rate_hz = int(n_fingers), float(threshold_n), float(control_rate_hz)
        self.watch_steps = {int(s) for s in watch_steps}
        self.n_steps = 0
        self._abs_error_sum = np.zeros(self.n_fingers)
        self._max_force = -np.inf
        self._touched = np.zeros(self.n_fingers, dtype=bool)
        self._contacts = 0              # fingers in contact, summed over steps
        self._first_over: int | None = None
        self._first_over_at_touch = False
        self._last_force_true: np.ndarray | None = None   # [F] N, the last step seen before any crossing
        self._relative: dict[int, np.ndarray] = {}
        self._last_relative: np.ndarray | None = None

    def update(self, force: np.ndarray, force_ref: np.ndarray, force_true: np.ndarray, object_pose: np.ndarray,
               palm_pose: np.ndarray) -> None:
        """Add the next k steps: force, force_ref (the metric's F_ref), force_true [k, F] N; poses [k, 7]."""
        force, force_ref = np.asarray(force, dtype=float), np.asarray(force_ref, dtype=float)
        force_true = np.asarray(force_true, dtype=float)
        k = force.shape[0]
        for label, arr in (("force", force), ("force_ref", force_ref), ("force_true", force_true)):
            if arr.shape != (k, self.n_fingers):
                raise ValueError(f"{label} must be [{k}, {self.n_fingers}], got {arr.shape}")
        if k == 0:
            return
        self._abs_error_sum += np.sum(np.abs(force - force_ref), axis=0)
        self._max_force = max(self._max_force, float(np.max(force_true)))
        in_contact = force_true > CONTACT_THRESHOLD_N
        self._touched |= np.any(in_contact, axis=0)
        self._contacts += int(np.sum(in_contact))
        if self._first_over is None:
            above = np.flatnonzero(np.max(force_true, axis=1) >= self.threshold_n)
            if above.size:
                step = int(above[0])
                self._first_over = self.n_steps + step
                # As over_force_at_first_touch: the step before the crossing is in this chunk or ended the last.
                before = force_true[step - 1] if step > 0 else self._last_force_true
                self._first_over_at_touch = _crossed_from_free(before, force_true[step], self.threshold_n)
            else:
                self._last_force_true = force_true[-1].copy()   # needed only until the first crossing
        relative = np.asarray(object_pose)[:, :3] - np.asarray(palm_pose)[:, :3]
        for step in self.watch_steps:
            if self.n_steps <= step < self.n_steps + k:
                self._relative[step] = relative[step - self.n_steps].copy()
        self._last_relative = relative[-1].copy()
        self.n_steps += k

    def _relative_at(self, step: int) -> np.ndarray:
        if step == self.n_steps - 1:
            return self._last_relative
        if step not in self._relative:
            raise ValueError(f"the hold metric needs step {step}, which was not among the watched steps")
        return self._relative[step]

    def outcome(self, controller: str, episode_index: int, object_family: str, perturbation: str, seed: int,
                timeline_s: dict) -> EpisodeOutcome:
        """The ``EpisodeOutcome`` ``score_episode`` gives on the whole arrays (timeline_s: phase times, s)."""
        if self.n_steps == 0:
            raise ValueError("no steps were scored")
        start, end = hold_window(timeline_s, self.control_rate_hz, self.n_steps)
        hold = hold_from_displacement(self._relative_at(start), self._relative_at(end))
        severe = is_severe_missing_contact(self._touched)
        over = self._max_force >= self.threshold_n
        held = bool(hold["held"])
        per_finger = self._abs_error_sum / self.n_steps
        return EpisodeOutcome(
            controller=controller, episode_index=int(episode_index), object_family=object_family,
            perturbation=perturbation, seed=int(seed), n_steps=self.n_steps,
            e_f=float(self._abs_error_sum.sum() / (self.n_steps * self.n_fingers)),
            per_finger_e_f=[float(v) for v in per_finger], max_force_n=float(self._max_force),
            threshold_n=self.threshold_n, over_force=over, active_fingers=[bool(a) for a in self._touched],
            active_fingers_time_avg=self._contacts / self.n_steps,
            over_force_phase=step_phase(self._first_over, timeline_s, self.control_rate_hz) if over else None,
            over_force_at_first_touch=self._first_over_at_touch,
            severe_missing=severe, held=held, object_slip_m=float(hold["object_slip_m"]),
            success=held and not over and not severe)


def summarize(outcomes: list[EpisodeOutcome], finger_names: tuple[str, ...] | list[str]) -> dict:
    """Aggregate one controller's outcomes.

    E_F: equal-weight mean (and sample std) over completed episodes; the rates'
    denominators are all episodes (a diverged simulation counts as not
    successful). Breakdowns per finger, per object family and per perturbation.
    """
    done = [o for o in outcomes if not o.failed]
    failed = [o for o in outcomes if o.failed]
    e_f = [o.e_f for o in done]

    def group(key) -> dict:
        out = {}
        for name in sorted({getattr(o, key) for o in outcomes}):
            members = [o for o in outcomes if getattr(o, key) == name]
            ok = [o for o in members if not o.failed]
            out[name] = {"episodes": len(members), "e_f_n": episode_mean(o.e_f for o in ok),
                         "success_rate": sum(o.success for o in members) / len(members),
                         "force_safe_success": sum(o.success for o in members),
                         "over_force": sum(o.over_force for o in ok),
                         "over_force_at_first_touch": sum(o.over_force_at_first_touch for o in ok),
                         "held": sum(o.held for o in ok),
                         "severe_missing_contact": sum(o.severe_missing for o in ok),
                         "sim_failed": len(members) - len(ok)}
        return out

    n_all, n_done = len(outcomes), len(done)
    time_avg = [o.active_fingers_time_avg for o in done if o.active_fingers_time_avg is not None]
    per_finger = (np.mean([o.per_finger_e_f for o in done], axis=0) if done
                  else np.full(len(finger_names), np.nan))
    return {
        "episodes": len(outcomes),
        "completed": len(done),
        "sim_failed": len(failed),
        "sim_failed_episodes": [{"episode_index": o.episode_index, "seed": o.seed, "perturbation": o.perturbation,
                                 "failed_at_step": o.failed_at_step, "reason": o.failure_reason} for o in failed],
        "e_f_n": episode_mean(e_f),
        "e_f_std_n": float(np.std(e_f, ddof=1)) if len(e_f) > 1 else float("nan"),
        "force_safe_success": sum(o.success for o in outcomes),
        "force_safe_success_rate": (sum(o.success for o in outcomes) / len(outcomes)) if outcomes else float("nan"),
        "held": sum(o.held for o in done),
        "over_force": sum(o.over_force for o in done),
        "severe_missing_contact": sum(o.severe_missing for o in done),
        "mean_active_fingers": episode_mean(sum(o.active_fingers) for o in done),
        "mean_active_fingers_time_avg": episode_mean(time_avg),
        # Where the over-force episodes first went over: onset (approach to squeeze), hold, release.
        "over_force_by_phase": {phase: sum(o.over_force_phase == phase for o in done) for phase in EPISODE_PHASES},
        # Over-force episodes whose first crossing was a finger's first sample in contact (an impact that no
        # feedback on the measured force could have stopped; over_force_at_first_touch).
        "over_force_at_first_touch": sum(o.over_force_at_first_touch for o in done),
        # 95 % intervals of each figure's mean over episodes (rates: Wilson; means: normal approximation).
        "ci95": {
            "e_f_n": mean_interval(e_f),
            "force_safe_success_rate": rate_interval(sum(o.success for o in outcomes), n_all),
            "over_force_rate": rate_interval(sum(o.over_force for o in done), n_done),
            "severe_missing_contact_rate": rate_interval(sum(o.severe_missing for o in done), n_done),
            "held_rate": rate_interval(sum(o.held for o in done), n_done),
            "mean_active_fingers": mean_interval([sum(o.active_fingers) for o in done]),
            "mean_active_fingers_time_avg": mean_interval(time_avg),
        },
        "per_finger_e_f_n": {name: float(v) for name, v in zip(finger_names, per_finger)},
        "per_object_family": group("object_family"),
        "per_perturbation": group("perturbation"),
    }
