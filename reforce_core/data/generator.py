"""Randomised grasp episodes in MuJoCo: the large-scale simulated interaction data.

Each *family* is one object instance, placed in front of the palm, with a
target grasp synthesised by closing every finger until its fingertip touches
(or it reaches its closing pose). Each *episode* of a family replays that grasp
with its own timing and force profile: staggered contact timing, a squeeze
depth beyond contact per finger (an exponential draw, so forces concentrate
near zero with a long positive tail), a hold with the object's support removed
(gravity on, optionally lifting the palm), force modulation, an optional
partial release, and a release that may leave a residual force. Some fingers
are sent to a pose short of contact and never touch (missing contact).

Everything is drawn from ``numpy.random.default_rng([base_seed, ...])``, so an
episode is a pure function of (config, episode_index, base_seed).
"""
from __future__ import annotations

import functools
import json
from dataclasses import asdict, dataclass, field

import numpy as np

from reforce_core.data.demonstrator import (
    MAX_REGULATION_STEP_RAD,
    REGULATION_RANGE_RAD,
    ForceRegulatedDemonstrator,
    ForceRegulatedPlan,
)
from reforce_core.data.episode import PHASES, EpisodeRecord
from reforce_core.data.hold import HOLD_SLIP_LIMIT_M, hold_result
from reforce_core.data.splits import DEFAULT_FRACTIONS, SPLITS, split_of_family
from reforce_core.hand import HandSpec, load_hand_spec
from reforce_core.sim.hand_sim import HandSim, SimConfig, SimulationUnstable
from reforce_core.sim.objects import OBJECT_FAMILIES, ObjectParams, check_family, sample_object
from reforce_core.sim.scene import DEFAULT_PALM_POSITION_M, ScenePlacement
from reforce_core.sim.sensors import ForceSensorConfig
from reforce_core.trajectory import min_jerk

CONTACT_THRESHOLD_N = 0.05
SEVERE_MISSING_FINGERS = 3      # this many fingers that never touch make an episode a severe missing contact
LIFT_DURATION_S = 0.5
PHASE_ID = {name: i for i, name in enumerate(PHASES)}
MOTION_MODES = ("force_regulated", "squeeze_depth")


def _positive(name: str, value) -> None:
    if not value > 0:
        raise ValueError(f"generator config field '{name}' must be positive, got {value!r}")


def _range(name: str, pair, allow_zero: bool = False) -> None:
    lo, hi = pair
    if not (lo <= hi) or (lo < 0 if allow_zero else lo <= 0):
        raise ValueError(f"generator config field '{name}' must be an increasing range of "
                         f"{'non-negative' if allow_zero else 'positive'} values, got {pair!r}")


@dataclass(frozen=True)
class GeneratorConfig:
    """How episodes are drawn. Durations in s, angles in rad, lengths in m, rates in Hz."""

    object_families: tuple[str, ...] = OBJECT_FAMILIES
    episodes_per_family: int = 4
    control_rate_hz: float = 100.0
    physics_rate_hz: float = 500.0
    split_seed: int = 0
    split_fractions: dict = field(default_factory=lambda: dict(DEFAULT_FRACTIONS))
    sensor: ForceSensorConfig = field(default_factory=ForceSensorConfig)
    # Object placement relative to the hand base (see reforce_core.sim.scene).
    palm_gap_m: tuple[float, float] = (0.002, 0.010)
    object_height_offset_m: tuple[float, float] = (-0.020, 0.010)
    object_along_finger_m: tuple[float, float] = (0.060, 0.080)
    thumb_opposition_rad: tuple[float, float] = (1.25, 1.45)
    # Grasp synthesis.
    synthesis_close_s: float = 1.0
    # Episode timing.
    approach_s: tuple[float, float] = (0.10, 0.30)
    close_s: tuple[float, float] = (0.30, 0.70)
    contact_stagger_s: float = 0.12
    squeeze_s: tuple[float, float] = (0.15, 0.40)
    hold_s: tuple[float, float] = (0.50, 1.00)
    partial_release_s: tuple[float, float] = (0.20, 0.40)
    release_s: tuple[float, float] = (0.20, 0.40)
    rest_s: tuple[float, float] = (0.10, 0.30)
    # Force profile.
    squeeze_depth_scale_rad: float = 0.04
    compliant_squeeze_depth_scale_rad: float = 0.08
    max_squeeze_depth_rad: float = 0.12
    hold_modulation: tuple[float, float] = (0.0, 0.5)
    missing_contact_prob: float = 0.08
    missing_contact_margin_rad: tuple[float, float] = (0.05, 0.25)
    partial_release_prob: float = 0.4
    partial_release_fraction: tuple[float, float] = (0.2, 0.6)
    residual_force_prob: float = 0.25
    lift_height_m: tuple[float, float] = (0.0, 0.02)
    # How fingers move beyond contact: "force_regulated" (default) drives each finger by an
    # integral law on its measured fingertip force toward a per-finger target-force profile;
    # "squeeze_depth" replays a planned squeeze depth open-loop.
    motion_mode: str = "force_regulated"
    force_level_mean_n: float = 1.0
    compliant_force_level_mean_n: float = 0.35
    force_level_range_n: tuple[float, float] = (0.15, 5.0)
    compliant_force_level_range_n: tuple[float, float] = (0.1, 1.5)
    force_gain_rad_per_ns: tuple[float, float] = (0.1, 0.6)
    residual_force_range_n: tuple[float, float] = (0.05, 0.3)
    retreat_rad: tuple[float, float] = (0.05, 0.3)
    object_jitter_m: tuple[float, float] = (0.0, 0.006)
    # Scales drawn per family on top of the object table's ranges (sim.objects.FAMILY_TABLE): sizes,
    # mass, friction and the contact time constant (larger = softer). (1, 1) leaves the draws as they
    # are; the shift suite (config/datasets/shift_*.yaml) moves them outside the training ranges.
    object_size_scale: tuple[float, float] = (1.0, 1.0)
    object_mass_scale: tuple[float, float] = (1.0, 1.0)
    object_friction_scale: tuple[float, float] = (1.0, 1.0)
    object_timeconst_scale: tuple[float, float] = (1.0, 1.0)
    # Force safety by construction (the demonstrations are the intended, safe contact): a finger's
    # target-force profile, hold modulation included, peaks at no more than this fraction of its
    # object's over-force threshold (ObjectParams.force_threshold_n: 3 N rigid, 1 N paper cup) ...
    peak_target_fraction: float = 0.6
    # ... and while a finger's measured force exceeds this fraction of the threshold the
    # demonstrator backs that finger off at its full regulation rate (a reflex against contact
    # transients, which an integral law answers too slowly).
    force_limit_fraction: float = 0.8
    # A demonstration is kept only when it is force-safe with a margin: it holds its object through
    # the hold, its peak contact force stays below accept_peak_fraction x the threshold, and fewer
    # than SEVERE_MISSING_FINGERS fingers never touch. Otherwise the episode's draws are made again
    # (attempt 1, 2, ...; each a pure function of the episode index, seed and attempt) up to
    # max_attempts times; the last attempt is kept either way and marked (params "demonstration_safe").
    accept_peak_fraction: float = 0.9
    max_attempts: int = 8
    # A family whose synthesised grasp touches with fewer fingers, or does not hold the object when
    # its touching fingers press with hold_test_force_fraction x the threshold and the support is
    # removed for hold_test_s, is drawn again (up to max_attempts).
    min_touching_fingers: int = 4
    hold_test_force_fraction: float = 0.3
    hold_test_s: float = 0.4

    def __post_init__(self):
        if not self.object_families:
            raise ValueError("generator config field 'object_families' must name at least one family")
        for family in self.object_families:
            try:
                check_family(family)
            except ValueError as err:
                raise ValueError(f"generator config field 'object_families': {err}") from None
        if int(self.episodes_per_family) != self.episodes_per_family:
            raise ValueError("generator config field 'episodes_per_family' must be an integer")
        _positive("episodes_per_family", self.episodes_per_family)
        _positive("control_rate_hz", self.control_rate_hz)
        _positive("physics_rate_hz", self.physics_rate_hz)
        try:
            SimConfig(self.control_rate_hz, self.physics_rate_hz, self.sensor)
        except ValueError as err:
            raise ValueError(f"generator config field 'physics_rate_hz': {err}") from None
        if set(self.split_fractions) != set(SPLITS) or abs(sum(self.split_fractions.values()) - 1) > 1e-9 or \
                any(v < 0 for v in self.split_fractions.values()):
            raise ValueError(f"generator config field 'split_fractions' must give {SPLITS} fractions summing to 1")
        for name in ("approach_s", "close_s", "squeeze_s", "hold_s", "partial_release_s", "release_s", "rest_s",
                     "object_along_finger_m", "thumb_opposition_rad", "missing_contact_margin_rad",
                     "partial_release_fraction"):
            _range(name, getattr(self, name))
        if self.motion_mode not in MOTION_MODES:
            raise ValueError(f"generator config field 'motion_mode' must be one of {', '.join(MOTION_MODES)}, "
                             f"got {self.motion_mode!r}")
        for name in ("force_level_range_n", "compliant_force_level_range_n", "force_gain_rad_per_ns",
                     "residual_force_range_n", "retreat_rad", "object_size_scale", "object_mass_scale",
                     "object_friction_scale", "object_timeconst_scale"):
            _range(name, getattr(self, name))
        for name in ("force_level_mean_n", "compliant_force_level_mean_n"):
            _positive(name, getattr(self, name))
        for name in ("palm_gap_m", "hold_modulation", "lift_height_m", "object_jitter_m"):
            _range(name, getattr(self, name), allow_zero=True)
        for name in ("synthesis_close_s", "squeeze_depth_scale_rad", "compliant_squeeze_depth_scale_rad",
                     "max_squeeze_depth_rad"):
            _positive(name, getattr(self, name))
        for name in ("missing_contact_prob", "partial_release_prob", "residual_force_prob"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"generator config field '{name}' must be a probability in [0, 1]")
        if self.contact_stagger_s < 0:
            raise ValueError("generator config field 'contact_stagger_s' must be non-negative")
        for name in ("peak_target_fraction", "force_limit_fraction"):
            if not 0 < getattr(self, name) <= 1:
                raise ValueError(f"generator config field '{name}' must be a fraction in (0, 1], "
                                 f"got {getattr(self, name)!r}")
        if not 0 < self.hold_test_force_fraction <= 1 or self.hold_test_s < 0:
            raise ValueError("generator config fields 'hold_test_force_fraction' (a fraction in (0, 1]) and "
                             "'hold_test_s' (s, non-negative) are out of range")
        if not 0 < self.accept_peak_fraction <= 1:
            raise ValueError(f"generator config field 'accept_peak_fraction' must be a fraction in (0, 1], "
                             f"got {self.accept_peak_fraction!r}")
        for name in ("max_attempts", "min_touching_fingers"):
            value = getattr(self, name)
            if int(value) != value or value < (1 if name == "max_attempts" else 0):
                raise ValueError(f"generator config field '{name}' must be an integer >= "
                                 f"{1 if name == 'max_attempts' else 0}, got {value!r}")
        if self.force_limit_fraction < self.peak_target_fraction:
            raise ValueError("generator config field 'force_limit_fraction' must be at least "
                             "'peak_target_fraction' (the reflex would fight the planned force)")

    @property
    def sim_config(self) -> SimConfig:
        return SimConfig(self.control_rate_hz, self.physics_rate_hz, self.sensor)

    def to_dict(self) -> dict:
        data = asdict(self)
        data["object_families"] = list(self.object_families)
        return json.loads(json.dumps(data))

    @classmethod
    def from_dict(cls, data: dict) -> "GeneratorConfig":
        known = {f for f in cls.__dataclass_fields__}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown generator config field(s): {', '.join(sorted(unknown))}")
        kwargs = dict(data)
        if "sensor" in kwargs and isinstance(kwargs["sensor"], dict):
            kwargs["sensor"] = ForceSensorConfig(**kwargs["sensor"])
        for name, value in list(kwargs.items()):
            if isinstance(value, list):
                kwargs[name] = tuple(value)
        return cls(**kwargs)


# ------------------------------------------------------------------ families
@dataclass(frozen=True)
class GraspFamily:
    """An object instance, its placement and the synthesised contact grasp."""

    family_index: int
    obj: ObjectParams
    placement: ScenePlacement
    q_open: np.ndarray
    q_contact: np.ndarray
    finger_touched: tuple[bool, ...]

    def to_dict(self) -> dict:
        return {
            "family_index": self.family_index,
            "object": self.obj.to_dict(),
            "palm_position_m": list(self.placement.palm_position_m),
            "object_in_base_m": list(self.placement.object_in_base_m),
            "q_open": [float(v) for v in self.q_open],
            "q_contact": [float(v) for v in self.q_contact],
            "finger_touched": list(self.finger_touched),
        }


def family_of(episode_index: int, config: GeneratorConfig) -> int:
    return episode_index // config.episodes_per_family


def closing_pose(spec: HandSpec, q_open: np.ndarray) -> np.ndarray:
    """Where each finger heads when closing: flexion joints near their upper limit, others as opened."""
    q = q_open.copy()
    flex = spec.flexion_mask
    q[flex] = spec.lower[flex] + 0.9 * (spec.upper[flex] - spec.lower[flex])
    return q


def open_pose(spec: HandSpec, thumb_opposition: float) -> np.ndarray:
    """Open hand with the thumb swung in front of the palm (thumb bend) and its flexion opened."""
    q = spec.clip(np.zeros(spec.n_joints))
    thumb = spec.finger_names.index("thumb")
    for j in spec.finger_joint_indices[thumb]:
        if spec.joint_roles[j] == "opposition":
            q[j] = thumb_opposition
        else:
            q[j] = spec.lower[j] + 0.25 * (0 - spec.lower[j]) if spec.lower[j] < 0 else spec.lower[j]
    return spec.clip(q)


def synthesise_family(config: GeneratorConfig, family_index: int, base_seed: int,
                      spec: HandSpec | None = None) -> GraspFamily:
    """Draw an object and placement, then close the fingers onto it to find the contact grasp.

    A grasp that touches with fewer than ``config.min_touching_fingers`` fingers, or that lets the
    object slip out in a short hold test (``family_holds``), is drawn again (attempt 1, 2, ... with
    their own random streams), up to ``config.max_attempts`` draws; the last one is kept either way."""
    spec = spec or _default_spec()
    for attempt in range(config.max_attempts):
        family = _synthesise_attempt(config, family_index, base_seed, spec, attempt)
        if sum(family.finger_touched) >= min(config.min_touching_fingers, spec.n_fingers) and \
                family_holds(config, family, spec):
            break
    return family


def family_holds(config: GeneratorConfig, family: GraspFamily, spec: HandSpec) -> bool:
    """Does the synthesised grasp hold its object? From the contact pose, each touching finger
    presses toward ``hold_test_force_fraction`` x the object's threshold (N) by the demonstrator's
    integral law (mid gain) for 0.2 s, then the support is removed for ``hold_test_s``; the object
    must move less than HOLD_SLIP_LIMIT_M / 2 relative to the palm."""
    if config.hold_test_s <= 0:
        return True
    sim = HandSim(spec, family.obj, family.placement, config.sim_config, sensor_seed=0)
    sim.reset(family.q_contact)
    target = config.hold_test_force_fraction * family.obj.force_threshold_n * np.asarray(family.finger_touched, float)
    gain = float(np.exp(np.mean(np.log(config.force_gain_rad_per_ns))))
    dt = sim.config.control_dt_s
    flexion = spec.flexion_mask.astype(float)
    regulation = np.zeros(spec.n_fingers)
    press_steps = int(round(0.2 / dt))
    start = None
    for t in range(press_steps + int(round(config.hold_test_s / dt))):
        if t == press_steps:
            sim.set_object_supported(False)
            start = sim.object_pose()[:3] - sim.palm_pose()[:3]
        step = np.clip(dt * gain * (target - sim.force_true()), -MAX_REGULATION_STEP_RAD, MAX_REGULATION_STEP_RAD)
        regulation = np.clip(regulation + step, *REGULATION_RANGE_RAD)
        try:
            sim.step(spec.clip(family.q_contact + regulation[spec.joint_finger] * flexion))
        except SimulationUnstable:
            return False
    slip = np.linalg.norm(sim.object_pose()[:3] - sim.palm_pose()[:3] - start)
    return bool(slip < HOLD_SLIP_LIMIT_M / 2)


OBJECT_SCALES = ("object_size_scale", "object_mass_scale", "object_friction_scale", "object_timeconst_scale")


def _scaled_object(config: GeneratorConfig, obj: ObjectParams, base_seed: int, family_index: int,
                   attempt: int) -> ObjectParams:
    """``obj`` with the config's object scales applied (drawn from their own stream, so that the
    default (1, 1) scales leave every other draw as it was)."""
    if all(tuple(getattr(config, name)) == (1.0, 1.0) for name in OBJECT_SCALES):
        return obj
    rng = np.random.default_rng([base_seed, family_index, 3, attempt])
    size, mass, friction, timeconst = (float(rng.uniform(*getattr(config, name))) for name in OBJECT_SCALES)
    return ObjectParams(obj.family, tuple(v * size for v in obj.size), obj.mass_kg * mass, obj.friction * friction,
                        obj.contact_timeconst_s * timeconst, obj.contact_dampratio)


def _synthesise_attempt(config: GeneratorConfig, family_index: int, base_seed: int, spec: HandSpec,
                        attempt: int) -> GraspFamily:
    # The object family is drawn once per family index, so redraws keep the families' mix.
    family = config.object_families[int(np.random.default_rng([base_seed, family_index, 1]).integers(
        len(config.object_families)))]
    rng = np.random.default_rng([base_seed, family_index, 1] + ([attempt] if attempt else []))
    if attempt:
        rng.integers(len(config.object_families))   # the same stream position as attempt 0's
    obj = _scaled_object(config, sample_object(family, rng), base_seed, family_index, attempt)
    placement = ScenePlacement(
        palm_position_m=DEFAULT_PALM_POSITION_M,
        object_in_base_m=(0.009 + obj.radius_toward_palm + float(rng.uniform(*config.palm_gap_m)),
                          float(rng.uniform(*config.object_height_offset_m)),
                          float(rng.uniform(*config.object_along_finger_m))))
    q_open = open_pose(spec, float(rng.uniform(*config.thumb_opposition_rad)))
    q_closed = closing_pose(spec, q_open)
    sim = HandSim(spec, obj, placement, config.sim_config, sensor_seed=0)
    sim.reset(q_open)
    n_steps = int(round(config.synthesis_close_s * config.control_rate_hz))
    q_cmd = q_open.copy()
    moving = np.ones(spec.n_fingers, dtype=bool)
    touched = np.zeros(spec.n_fingers, dtype=bool)
    increment = (q_closed - q_open) / n_steps
    for _ in range(n_steps + 10):
        for finger, joints in enumerate(spec.finger_joint_indices):
            if moving[finger]:
                idx = list(joints)
                q_cmd[idx] = np.minimum(q_cmd[idx] + increment[idx], np.maximum(q_closed[idx], q_open[idx]))
        sim.step(q_cmd)
        force = sim.force_true()
        newly = moving & (force > CONTACT_THRESHOLD_N)
        # The set-point runs ahead of the lagging finger: the contact pose is where the finger *is*.
        q_obs = sim.q_obs()
        for finger in np.flatnonzero(newly):
            idx = list(spec.finger_joint_indices[finger])
            q_cmd[idx] = q_obs[idx]
        touched |= newly
        moving &= ~newly
    return GraspFamily(family_index, obj, placement, q_open, spec.clip(q_cmd), tuple(bool(t) for t in touched))


@functools.lru_cache(maxsize=1)
def _default_spec() -> HandSpec:
    return load_hand_spec()


@functools.lru_cache(maxsize=8)
def _cached_family(config_json: str, family_index: int, base_seed: int) -> GraspFamily:
    return synthesise_family(GeneratorConfig.from_dict(json.loads(config_json)), family_index, base_seed)


# ------------------------------------------------------------------ episodes
def _piecewise(times: np.ndarray, knots: list[tuple[float, float]]) -> np.ndarray:
    """Minimum-jerk interpolation through (time, value) knots; flat outside."""
    out = np.full_like(times, knots[0][1], dtype=float)
    for (t0, v0), (t1, v1) in zip(knots[:-1], knots[1:]):
        if t1 <= t0:
            out[times >= t1] = v1
            continue
        inside = times >= t0
        out[inside] = v0 + (v1 - v0) * min_jerk((times[inside] - t0) / (t1 - t0))
    return out


def plan_episode(config: GeneratorConfig, family: GraspFamily, rng: np.random.Generator,
                 spec: HandSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict, ForceRegulatedPlan]:
    """Open-loop commanded joints [T, J] (rad), phase ids [T], palm lift [T] (m), the drawn
    parameters, and the force-regulated plan (used when ``motion_mode`` is "force_regulated")."""
    u = lambda pair: float(rng.uniform(*pair))  # noqa: E731
    t_approach, t_close, t_squeeze = u(config.approach_s), u(config.close_s), u(config.squeeze_s)
    t_hold, t_release, t_rest = u(config.hold_s), u(config.release_s), u(config.rest_s)
    partial = bool(rng.random() < config.partial_release_prob)
    t_partial = u(config.partial_release_s) if partial else 0.0
    close_start = t_approach
    contact_time = close_start + t_close
    squeeze_end = contact_time + config.contact_stagger_s + t_squeeze
    hold_end = squeeze_end + t_hold
    partial_end = hold_end + t_partial
    release_end = partial_end + t_release
    duration = release_end + t_rest
    dt = 1.0 / config.control_rate_hz
    times = np.arange(int(np.ceil(duration / dt))) * dt

    depth_scale = config.compliant_squeeze_depth_scale_rad if family.obj.compliant else config.squeeze_depth_scale_rad
    q_cmd = np.empty((times.size, spec.n_joints))
    q_approach = np.empty((times.size, spec.n_joints))
    force_target = np.zeros((times.size, spec.n_fingers))
    retreat = np.zeros((times.size, spec.n_fingers))
    gains = np.zeros(spec.n_fingers)
    contact_times = np.zeros(spec.n_fingers)
    compliant = family.obj.compliant
    level_mean = config.compliant_force_level_mean_n if compliant else config.force_level_mean_n
    level_range = config.compliant_force_level_range_n if compliant else config.force_level_range_n
    finger_params = []
    for finger, joints in enumerate(spec.finger_joint_indices):
        idx = list(joints)
        direction = spec.flexion_mask[idx].astype(float)
        stagger = float(rng.uniform(-config.contact_stagger_s, config.contact_stagger_s))
        missing = bool(rng.random() < config.missing_contact_prob) or not family.finger_touched[finger]
        depth = min(float(rng.exponential(depth_scale)), config.max_squeeze_depth_rad)
        modulation = u(config.hold_modulation)
        mod_freq = float(rng.uniform(0.5, 2.0))
        partial_fraction = u(config.partial_release_fraction)
        residual = bool(rng.random() < config.residual_force_prob)
        release_to = float(rng.uniform(0.0, 0.3)) * depth if residual else -float(rng.uniform(0.05, 0.3))
        q_target = family.q_contact[idx].copy()
        if missing:
            q_target = q_target - u(config.missing_contact_margin_rad) * direction
            depth = 0.0
            release_to = min(release_to, 0.0)
        t_contact = contact_time + stagger
        # Approach: open -> contact pose.
        alpha = min_jerk((times - close_start) / max(t_contact - close_start, dt))
        q_finger = family.q_open[idx][None, :] + alpha[:, None] * (q_target - family.q_open[idx])[None, :]
        q_approach[:, idx] = q_finger
        # Force-regulated mode: a target-force profile and a retreat after the release.
        level = 0.0 if missing else float(np.clip(rng.exponential(level_mean), *level_range))
        # Force-safe by construction: the modulated hold peaks at level * (1 + modulation).
        level = min(level, config.peak_target_fraction * family.obj.force_threshold_n / (1.0 + modulation))
        residual_level = u(config.residual_force_range_n) if (residual and not missing) else 0.0
        force_knots = [(t_contact, 0.0), (squeeze_end, level), (hold_end, level)]
        if partial:
            force_knots += [(partial_end, level * partial_fraction)]
        force_knots += [(release_end, residual_level), (duration, residual_level)]
        target = _piecewise(times, force_knots)
        target[times < t_contact] = 0.0
        hold_mask = (times >= squeeze_end) & (times < hold_end)
        target[hold_mask] *= 1.0 + modulation * np.sin(2 * np.pi * mod_freq * (times[hold_mask] - squeeze_end))
        force_target[:, finger] = target
        retreat_to = 0.0 if residual_level > 0 else u(config.retreat_rad)
        retreat[:, finger] = _piecewise(times, [(partial_end, 0.0), (release_end, retreat_to)])
        lo, hi = np.log(config.force_gain_rad_per_ns)
        gains[finger] = float(np.exp(rng.uniform(lo, hi)))
        contact_times[finger] = t_contact
        # Beyond contact: a scalar squeeze coordinate along the flexion joints.
        knots = [(t_contact, 0.0), (squeeze_end, depth), (hold_end, depth)]
        if partial:
            knots += [(partial_end, depth * partial_fraction)]
        knots += [(release_end, release_to), (duration, release_to)]
        squeeze = _piecewise(times, knots)
        hold = (times >= squeeze_end) & (times < hold_end)
        squeeze[hold] *= 1.0 + modulation * np.sin(2 * np.pi * mod_freq * (times[hold] - squeeze_end))
        after_contact = times >= t_contact
        q_finger[after_contact] = q_target[None, :] + squeeze[after_contact, None] * direction[None, :]
        q_cmd[:, idx] = q_finger
        finger_params.append(dict(stagger_s=stagger, missing=missing, squeeze_depth_rad=depth,
                                  hold_modulation=modulation, modulation_hz=mod_freq,
                                  partial_fraction=partial_fraction if partial else None,
                                  release_to_rad=release_to, residual=residual, force_level_n=level,
                                  residual_force_n=residual_level, retreat_rad=retreat_to,
                                  force_gain_rad_per_ns=float(gains[finger]), contact_time_s=t_contact))
    q_cmd = spec.clip(q_cmd)
    phase = np.full(times.size, PHASE_ID["approach"], dtype=np.int8)
    for name, start in (("close", close_start), ("squeeze", contact_time), ("hold", squeeze_end),
                        ("partial_release", hold_end if partial else np.inf), ("release", partial_end),
                        ("rest", release_end)):
        phase[times >= start] = PHASE_ID[name]
    lift_height = u(config.lift_height_m)
    lift = _piecewise(times, [(squeeze_end, 0.0), (squeeze_end + LIFT_DURATION_S, lift_height)])
    params = dict(timeline_s=dict(close_start=close_start, contact=contact_time, squeeze_end=squeeze_end,
                                  hold_end=hold_end, partial_end=partial_end, release_end=release_end,
                                  duration=duration),
                  partial_release=partial, lift_height_m=lift_height, motion_mode=config.motion_mode,
                  fingers=finger_params)
    force_limit = np.full(spec.n_fingers, config.force_limit_fraction * family.obj.force_threshold_n)
    regulated = ForceRegulatedPlan(times, q_approach, force_target, retreat, gains, contact_times,
                                   force_limit_n=force_limit)
    return q_cmd, phase, lift, params, regulated


@dataclass
class EpisodePlan:
    """Everything drawn for one episode before it is simulated (``plan_episode`` plus the world)."""

    family_index: int
    family: GraspFamily
    sensor_seed: int
    q_plan: np.ndarray          # [T, J] rad, open-loop commands (the squeeze_depth mode's)
    phase: np.ndarray           # [T] phase ids
    lift: np.ndarray            # [T] m, palm lift
    plan_params: dict
    regulated: ForceRegulatedPlan
    placement: ScenePlacement   # the jittered object placement that is simulated


def episode_plan(config: GeneratorConfig, episode_index: int, base_seed: int,
                 spec: HandSpec | None = None, attempt: int = 0) -> EpisodePlan:
    """The draws of episode ``episode_index``, attempt ``attempt`` (a pure function of its arguments).
    ``generate_episode`` simulates them (and draws again while the demonstration is not force-safe);
    closed-loop relabelling (``tracker.closed_loop``) re-creates the demonstrator from the attempt
    stored with the episode (``params["attempt"]``)."""
    spec = spec or _default_spec()
    family_index = family_of(episode_index, config)
    family = _cached_family(json.dumps(config.to_dict(), sort_keys=True), family_index, base_seed)
    rng = np.random.default_rng([base_seed, episode_index, 2] + ([attempt] if attempt else []))
    sensor_seed = int(rng.integers(2**31))
    q_plan, phase, lift, plan_params, regulated = plan_episode(config, family, rng, spec)
    # The object sits a little off where the grasp was synthesised, so contact comes earlier or
    # later than planned.
    jitter = rng.normal(size=3)
    jitter *= float(rng.uniform(*config.object_jitter_m)) / max(np.linalg.norm(jitter), 1e-12)
    nominal = np.asarray(family.placement.object_in_base_m, dtype=float)
    jittered = nominal + jitter
    jittered[0] = max(jittered[0], nominal[0] - float(config.palm_gap_m[0]) + 0.001)  # never inside the palm
    placement = ScenePlacement(family.placement.palm_position_m, tuple(float(v) for v in jittered))
    return EpisodePlan(family_index, family, sensor_seed, q_plan, phase, lift, plan_params, regulated, placement)


def generate_episode(config: GeneratorConfig, episode_index: int, base_seed: int,
                     spec: HandSpec | None = None) -> EpisodeRecord:
    """Simulate episode ``episode_index``: a pure function of (config, episode_index, base_seed).

    Draws again (``episode_plan``'s attempt 1, 2, ...) while the demonstration is not force-safe
    with the config's margin (``demonstration_is_safe``), up to ``config.max_attempts`` draws."""
    spec = spec or _default_spec()
    for attempt in range(config.max_attempts):
        record = _simulate_attempt(config, episode_index, base_seed, spec, attempt)
        safe = (not record.failed) and demonstration_is_safe(record, config)
        if safe:
            break
    record.params["attempt"] = attempt
    record.params["demonstration_safe"] = bool(safe)
    return record


def demonstration_is_safe(record: EpisodeRecord, config: GeneratorConfig) -> bool:
    """The generator's acceptance test: the demonstration held its object through the hold, its
    peak contact force (force_true, N) stayed below ``accept_peak_fraction`` x its object's
    threshold, and fewer than SEVERE_MISSING_FINGERS fingers never touched."""
    threshold = ObjectParams.from_dict(record.params["family"]["object"]).force_threshold_n
    held = bool((record.params.get("hold_result") or {}).get("held", False))
    force = np.asarray(record.force_true)
    never_touched = int(np.sum(~np.any(force > CONTACT_THRESHOLD_N, axis=0)))
    return held and float(force.max()) < config.accept_peak_fraction * threshold and \
        never_touched < SEVERE_MISSING_FINGERS


def _simulate_attempt(config: GeneratorConfig, episode_index: int, base_seed: int, spec: HandSpec,
                      attempt: int) -> EpisodeRecord:
    drawn = episode_plan(config, episode_index, base_seed, spec, attempt)
    family_index, family, sensor_seed = drawn.family_index, drawn.family, drawn.sensor_seed
    q_plan, phase, lift, plan_params, regulated = drawn.q_plan, drawn.phase, drawn.lift, drawn.plan_params, \
        drawn.regulated
    placement = drawn.placement
    sim = HandSim(spec, family.obj, placement, config.sim_config, sensor_seed=sensor_seed)
    sim.reset(q_plan[0])
    demonstrator = ForceRegulatedDemonstrator(regulated, spec, sim.config.control_dt_s) \
        if config.motion_mode == "force_regulated" else None
    n = q_plan.shape[0]
    rec = {k: np.zeros((n, w)) for k, w in (("q_obs", spec.n_joints), ("q_cmd", spec.n_joints),
                                            ("force", spec.n_fingers), ("force_true", spec.n_fingers),
                                            ("palm_pose", 7), ("object_pose", 7))}
    hold_start = plan_params["timeline_s"]["squeeze_end"]
    palm_home = np.asarray(family.placement.palm_position_m, dtype=float)
    failed, reason, recorded = False, "", n
    for t in range(n):
        sim.read_into(rec["q_obs"][t], rec["force"][t], rec["force_true"][t], rec["palm_pose"][t],
                      rec["object_pose"][t])
        q_command = q_plan[t] if demonstrator is None else demonstrator.command(t, rec["force"][t])
        rec["q_cmd"][t] = q_command
        if t * sim.config.control_dt_s >= hold_start:
            sim.set_object_supported(False)
        sim.set_palm_pose(palm_home + np.array([0.0, 0.0, lift[t]]))
        try:
            sim.step(q_command)
        except SimulationUnstable as err:
            failed, reason, recorded = True, str(err), t + 1
            break
    arrays = {k: v[:recorded].astype(np.float32) for k, v in rec.items()}
    family_params = family.to_dict()
    family_params["synthesis_object_in_base_m"] = family_params["object_in_base_m"]
    family_params["object_in_base_m"] = list(placement.object_in_base_m)
    params = dict(family=family_params, plan=plan_params, sensor_seed=sensor_seed,
                  hold_result=None if failed else hold_result(arrays["object_pose"], arrays["palm_pose"],
                                                               plan_params["timeline_s"], config.control_rate_hz))
    return EpisodeRecord(
        episode_index=episode_index, family_index=family_index, seed=base_seed,
        split=split_of_family(family_index, config.split_seed, config.split_fractions),
        control_rate_hz=config.control_rate_hz, phase=phase[:recorded], params=params,
        failed=failed, failure_reason=reason, **arrays)
