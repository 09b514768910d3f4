"""Evaluation scenarios: a held-out demonstration episode, re-simulated under a named perturbation.

A scenario re-creates the demonstration's world from ``EpisodeRecord.params``
(same object, placement, palm lift, support release at the hold start, sensor
seed) and gives every controller the same reference stream:

- q*_t, F*_t: as the tracker is trained (``data.reference.future_window_mean``):
  the mean of the demonstration's commanded joints ``q_cmd`` and measured
  forces ``force`` over frames t+1 … t+K_t, K_t = min(H, T−1−t), H = 16 by
  default; the last frame (no future) repeats its own values.
  ``reference_mode="instant"`` uses q*_t = q_cmd_t and F*_t = force_t instead
  (replay then re-creates the demonstration exactly; used by tests).
- F_ref for the metric: the demonstration's instantaneous force at frame t
  (``force_true`` by default; see ``evaluation.metrics``).

Perturbation families (all drawn from ``numpy.random.default_rng([seed, episode, family code])``):

- ``nominal``: none.
- ``joint_offset``: every finger's flexion joints of q* get one constant
  offset, |offset| ~ U(0.05, 0.15) rad with a random sign per finger (the size
  of a kinematic retargeting error). F* is unchanged.
- ``object_shift``: object sizes × U(0.9, 1.1) and the object moved by a
  vector of length U(5, 10) mm in a random direction (hand base frame); the
  clearance to the palm is kept ≥ 1 mm so the object never starts inside it.
- ``stiffness``: contact time constant × a log-uniform draw in [0.5, 2]
  (softer or stiffer contact).
- ``sensor``: tactile noise σ = 0.05 N and a latency of 2 or 3 control steps
  (the demonstration's bias model is kept).
- suite ``default``: each episode draws one of the five families above,
  uniformly.

Suites: each family name is also a suite of that family alone; ``default`` mixes them.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import numpy as np

from reforce_core.data.episode import EpisodeRecord
from reforce_core.data.generator import LIFT_DURATION_S
from reforce_core.data.reference import future_mean_reference
from reforce_core.sim.hand_sim import SimConfig
from reforce_core.sim.objects import ObjectParams
from reforce_core.sim.scene import ScenePlacement
from reforce_core.sim.sensors import ForceSensorConfig
from reforce_core.trajectory import min_jerk

FAMILIES = ("nominal", "joint_offset", "object_shift", "stiffness", "sensor")
SUITES = FAMILIES + ("default",)
REFERENCE_MODES = ("future_mean", "instant")
DEFAULT_HORIZON_FRAMES = 16
PALM_CLEARANCE_M = 0.009   # the palm surface's offset from the base frame along x (generator placement)
MIN_GAP_M = 0.001

JOINT_OFFSET_RANGE_RAD = (0.05, 0.15)
SIZE_SCALE_RANGE = (0.9, 1.1)
SHIFT_RANGE_M = (0.005, 0.010)
TIMECONST_SCALE_RANGE = (0.5, 2.0)
SENSOR_NOISE_N = 0.05
SENSOR_LATENCY_STEPS = (2, 3)


def check_suite(name: str) -> str:
    if name not in SUITES:
        raise ValueError(f"unknown suite '{name}'; valid suites: {', '.join(SUITES)}")
    return name


def check_reference_mode(name: str) -> str:
    if name not in REFERENCE_MODES:
        raise ValueError(f"unknown reference mode '{name}'; valid: {', '.join(REFERENCE_MODES)}")
    return name


@dataclass(frozen=True)
class Perturbation:
    """What a scenario changes. Angles rad, lengths m, forces N, latency in control steps."""

    family: str = "nominal"
    finger_offset_rad: tuple[float, ...] = ()     # per finger, added to its flexion joints of q*
    size_scale: float = 1.0
    shift_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    timeconst_scale: float = 1.0
    sensor_noise_n: float | None = None           # None: the dataset's sensor model
    sensor_latency_steps: int | None = None

    def to_dict(self) -> dict:
        data = asdict(self)
        data["finger_offset_rad"] = list(self.finger_offset_rad)
        data["shift_m"] = list(self.shift_m)
        return data


def draw_perturbation(family: str, n_fingers: int, rng: np.random.Generator) -> Perturbation:
    """One perturbation of ``family`` (see the module docstring for the ranges)."""
    if family == "nominal":
        return Perturbation()
    if family == "joint_offset":
        size = rng.uniform(*JOINT_OFFSET_RANGE_RAD, n_fingers)
        sign = np.where(rng.random(n_fingers) < 0.5, -1.0, 1.0)
        return Perturbation(family, finger_offset_rad=tuple(float(v) for v in size * sign))
    if family == "object_shift":
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        shift = direction * rng.uniform(*SHIFT_RANGE_M)
        return Perturbation(family, size_scale=float(rng.uniform(*SIZE_SCALE_RANGE)),
                            shift_m=tuple(float(v) for v in shift))
    if family == "stiffness":
        lo, hi = np.log(TIMECONST_SCALE_RANGE)
        return Perturbation(family, timeconst_scale=float(np.exp(rng.uniform(lo, hi))))
    if family == "sensor":
        latency = int(rng.integers(SENSOR_LATENCY_STEPS[0], SENSOR_LATENCY_STEPS[1] + 1))
        return Perturbation(family, sensor_noise_n=SENSOR_NOISE_N, sensor_latency_steps=latency)
    raise ValueError(f"unknown perturbation family '{family}'; valid: {', '.join(FAMILIES)}")


def suite_perturbation(suite: str, episode_index: int, seed: int, n_fingers: int) -> Perturbation:
    """The perturbation suite ``suite`` gives episode ``episode_index`` under ``seed`` (deterministic)."""
    check_suite(suite)
    if suite == "default":
        chooser = np.random.default_rng([seed, episode_index, 99])
        family = FAMILIES[int(chooser.integers(len(FAMILIES)))]
    else:
        family = suite
    rng = np.random.default_rng([seed, episode_index, FAMILIES.index(family)])
    return draw_perturbation(family, n_fingers, rng)


@dataclass(frozen=True)
class ScenarioRef:
    """A light handle that travels to workers: which episode, which perturbation."""

    episode_index: int
    perturbation: Perturbation
    seed: int = 0


@dataclass
class Scenario:
    """Everything a rollout needs, built from one demonstration and one perturbation.

    Arrays per control step t = 0 … T−1: q_ref [T,J] rad and force_ref [T,F] N
    (the controllers' reference), force_metric_ref [T,F] N (the metric's F_ref),
    lift_m [T] (palm height above its home, m).
    """

    episode_index: int
    object_family: str
    perturbation: Perturbation
    obj: ObjectParams
    placement: ScenePlacement
    sim_config: SimConfig
    sensor_seed: int
    q_initial: np.ndarray
    q_ref: np.ndarray
    force_ref: np.ndarray
    force_metric_ref: np.ndarray
    demo_force_true: np.ndarray
    demo_force: np.ndarray
    demo_q_obs: np.ndarray
    lift_m: np.ndarray
    hold_start_s: float
    timeline_s: dict
    control_rate_hz: float
    seed: int = 0
    extra: dict = field(default_factory=dict)

    @property
    def n_steps(self) -> int:
        return int(self.q_ref.shape[0])


def palm_lift_profile(n_steps: int, control_rate_hz: float, hold_start_s: float, lift_height_m: float) -> np.ndarray:
    """Palm height above home per step (m): minimum-jerk rise over LIFT_DURATION_S from the hold start."""
    times = np.arange(n_steps) / control_rate_hz
    return lift_height_m * min_jerk((times - hold_start_s) / LIFT_DURATION_S)


def perturbed_world(obj: ObjectParams, placement: ScenePlacement, sim_config: SimConfig,
                    perturbation: Perturbation) -> tuple[ObjectParams, ScenePlacement, SimConfig]:
    """(object, placement, sim config) under ``perturbation``: object size and contact softness scaled,
    the object shifted (m; its surface kept at least MIN_GAP_M in front of the palm), sensor noise (N) and
    latency (steps) replaced where the perturbation sets them."""
    if perturbation.size_scale != 1.0 or perturbation.timeconst_scale != 1.0:
        obj = obj.scaled(size_scale=perturbation.size_scale, timeconst_scale=perturbation.timeconst_scale)
    if perturbation.size_scale != 1.0 or any(perturbation.shift_m):
        # Keep the object's surface at least MIN_GAP_M in front of the palm.
        position = np.asarray(placement.object_in_base_m, dtype=float) + np.asarray(perturbation.shift_m)
        position[0] = max(position[0], PALM_CLEARANCE_M + obj.radius_toward_palm + MIN_GAP_M)
        placement = ScenePlacement(placement.palm_position_m, tuple(float(v) for v in position))
    sensor = sim_config.sensor
    if perturbation.sensor_noise_n is not None or perturbation.sensor_latency_steps is not None:
        sensor = ForceSensorConfig(
            noise_std_n=sensor.noise_std_n if perturbation.sensor_noise_n is None else perturbation.sensor_noise_n,
            bias_std_n=sensor.bias_std_n,
            latency_steps=sensor.latency_steps if perturbation.sensor_latency_steps is None
            else perturbation.sensor_latency_steps)
    return obj, placement, replace(sim_config, sensor=sensor)


def build_scenario(record: EpisodeRecord, perturbation: Perturbation, sim_config: SimConfig, spec,
                   horizon_frames: int = DEFAULT_HORIZON_FRAMES, reference_mode: str = "future_mean",
                   metric_force: str = "true", seed: int = 0) -> Scenario:
    """Re-create ``record``'s world under ``perturbation``; ``sim_config`` is the dataset's (rates, sensor)."""
    check_reference_mode(reference_mode)
    if metric_force not in ("true", "measured"):
        raise ValueError(f"metric_force must be 'true' or 'measured', got {metric_force!r}")
    family = record.params["family"]
    plan = record.params["plan"]
    obj = ObjectParams.from_dict(family["object"])
    placement = ScenePlacement(tuple(family["palm_position_m"]), tuple(family["object_in_base_m"]))
    obj, placement, config = perturbed_world(obj, placement, sim_config, perturbation)

    q_cmd = np.asarray(record.q_cmd, dtype=np.float64)
    force = np.asarray(record.force, dtype=np.float64)
    if reference_mode == "future_mean":
        q_ref, force_ref = future_mean_reference(q_cmd, horizon_frames), future_mean_reference(force, horizon_frames)
    else:
        q_ref, force_ref = q_cmd.copy(), force.copy()
    if perturbation.finger_offset_rad:
        offset = np.zeros(spec.n_joints)
        for f, joints in enumerate(spec.finger_joint_indices):
            for j in joints:
                if spec.flexion_mask[j]:
                    offset[j] = perturbation.finger_offset_rad[f]
        q_ref = spec.clip(q_ref + offset)
    timeline = dict(plan["timeline_s"])
    hold_start = float(timeline["squeeze_end"])
    n = record.n_steps
    metric_ref = record.force_true if metric_force == "true" else record.force
    return Scenario(
        episode_index=record.episode_index, object_family=obj.family, perturbation=perturbation, obj=obj,
        placement=placement, sim_config=config, sensor_seed=int(record.params["sensor_seed"]),
        q_initial=q_cmd[0].copy(), q_ref=q_ref, force_ref=force_ref,
        force_metric_ref=np.asarray(metric_ref, dtype=np.float64),
        demo_force_true=np.asarray(record.force_true, dtype=np.float64), demo_force=force,
        demo_q_obs=np.asarray(record.q_obs, dtype=np.float64),
        lift_m=palm_lift_profile(n, record.control_rate_hz, hold_start, float(plan["lift_height_m"])),
        hold_start_s=hold_start, timeline_s=timeline, control_rate_hz=float(record.control_rate_hz), seed=seed)
