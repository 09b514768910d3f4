"""The synthetic operator: what a person wearing the glove would have produced for a demonstration.

No glove is attached to this machine, so teleoperation is driven by a generated episode
(``reforce_core.data``): the demonstration's commanded joints ``q_cmd`` [T, J] rad and measured
fingertip forces ``force`` [T, F] N at the control rate. The model, step by step:

**Hand pose -> human keypoints** (``HumanHandModel.human_keypoints``). The robot's own 21 keypoints
(``robot_keypoints(spec, q)``, hand frame, m) are moved onto a human hand of plausible size by
*scaling positions*, per finger: the wrist stays at the origin; each finger's base keypoint
(thumb CMC, other MCPs) is scaled about the wrist by ``palm_scale`` (human wrist-to-middle-MCP
over the robot's); the finger's other keypoints keep their offsets from the base, scaled by
``finger_length_m[finger] / robot finger length`` (the robot's base-to-tip path length with
every joint at 0). The finger's joint angles, so its curl, are the robot's; its size is the
human's. Default lengths are an adult's (wrist to middle MCP 95 mm; fingers from the base,
thumb 106, index 82, middle 91, ring 87, pinky 68 mm).

**Keypoints -> glove skeleton.** ``keypoints_to_skeleton`` (``reforce_core.human.glove_skeleton``,
the inverse of glove_node's mapping) gives the Manus 25-node positions in the glove's own
left-handed frame, so glove_node's frame change and 25 -> 21 mapping are exercised for real.

**Glove timing and noise** (``GloveModel``). Samples at ``rate_hz`` (90 Hz); sample k is stamped
``t_k = k / rate_hz`` and shows the hand as it was ``latency_s`` earlier (sensing and processing
delay the glove does not compensate; the demonstration is linearly interpolated in joint space,
and held at its first frame before it starts). Every node position carries correlated noise:
a first-order (AR(1)) process with standard deviation ``noise_m`` and time constant
``noise_time_constant_s``, independent per node and axis.

**Fingertip forces -> FSR counts.** The demonstration's measured forces, at their own 100 Hz
sample times, through ``FsrSensorModel`` (hysteresis, divider, noise, saturation), plus a
``fsr_offset_s`` between the two devices' first samples.

All randomness is seeded (``seed``). Times are s from the first glove sample.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Callable

import numpy as np

from reforce_core.hand.spec import HandSpec
from reforce_core.human.fsr_sensor_model import FsrSensorConfig, FsrSensorModel
from reforce_core.retarget.keypoints import FINGER_BASES, FINGER_KEYPOINTS, FINGER_ORDER, WRIST

DEFAULT_FINGER_LENGTH_M = {"thumb": 0.106, "index": 0.082, "middle": 0.091, "ring": 0.087, "pinky": 0.068}
"""Base-to-tip length of an adult's fingers (m): thumb from the CMC joint, the others from the MCP."""
DEFAULT_PALM_LENGTH_M = 0.095
"""An adult's wrist-to-middle-MCP distance (m)."""
PALM_REFERENCE_FINGER = "middle"


@dataclass(frozen=True)
class HumanHandModel:
    """Size of the synthetic operator's hand: ``palm_length_m`` (wrist to the middle finger's base, m)
    and ``finger_length_m`` (finger name -> base-to-tip length, m)."""

    palm_length_m: float = DEFAULT_PALM_LENGTH_M
    finger_length_m: dict = field(default_factory=lambda: dict(DEFAULT_FINGER_LENGTH_M))

    def __post_init__(self):
        if not (np.isfinite(self.palm_length_m) and 0.03 < self.palm_length_m < 0.3):
            raise ValueError(f"palm_length_m must be a plausible palm length (0.03-0.3 m), got {self.palm_length_m}")
        missing = [f for f in FINGER_ORDER if f not in self.finger_length_m]
        if missing:
            raise ValueError(f"finger_length_m lacks {', '.join(missing)}")
        for finger, length in self.finger_length_m.items():
            if not (np.isfinite(length) and 0.02 < length < 0.25):
                raise ValueError(f"finger_length_m[{finger}] must be 0.02-0.25 m, got {length}")

    def scales(self, robot_flat_keypoints: np.ndarray) -> tuple[float, np.ndarray]:
        """(palm scale, per-finger scale [5]) from the robot's keypoints with every joint at 0 ([21, 3] m)."""
        flat = np.asarray(robot_flat_keypoints, dtype=float)
        palm_robot = np.linalg.norm(flat[FINGER_KEYPOINTS[PALM_REFERENCE_FINGER][0]] - flat[WRIST])
        finger_scale = []
        for finger in FINGER_ORDER:
            chain = flat[list(FINGER_KEYPOINTS[finger])]
            robot_length = float(np.sum(np.linalg.norm(np.diff(chain, axis=0), axis=1)))
            finger_scale.append(self.finger_length_m[finger] / robot_length)
        return self.palm_length_m / palm_robot, np.array(finger_scale)

    def human_keypoints(self, robot_kp: np.ndarray, robot_flat_keypoints: np.ndarray) -> np.ndarray:
        """Human keypoints ``[..., 21, 3]`` (m, hand frame) of robot keypoints ``[..., 21, 3]`` (see the module)."""
        palm_scale, finger_scale = self.scales(robot_flat_keypoints)
        robot = np.asarray(robot_kp, dtype=float)
        human = np.zeros_like(robot)
        wrist = robot[..., WRIST:WRIST + 1, :]
        for i, finger in enumerate(FINGER_ORDER):
            idx = list(FINGER_KEYPOINTS[finger])
            base = robot[..., idx[0]:idx[0] + 1, :]
            human_base = palm_scale * (base - wrist)
            human[..., idx, :] = human_base + finger_scale[i] * (robot[..., idx, :] - base)
        return human

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class GloveModel:
    """The glove's sampling: ``rate_hz`` (Hz), ``latency_s`` (s the pose lags its stamp), position noise
    ``noise_m`` (std, m) with time constant ``noise_time_constant_s`` (s)."""

    rate_hz: float = 90.0
    latency_s: float = 0.025
    noise_m: float = 0.0015
    noise_time_constant_s: float = 0.05

    def __post_init__(self):
        if not (np.isfinite(self.rate_hz) and 10 <= self.rate_hz <= 1000):
            raise ValueError(f"rate_hz must be 10-1000 Hz, got {self.rate_hz}")
        if not (np.isfinite(self.latency_s) and 0 <= self.latency_s < 1):
            raise ValueError(f"latency_s must be in [0, 1) s, got {self.latency_s}")
        if not (np.isfinite(self.noise_m) and 0 <= self.noise_m < 0.05):
            raise ValueError(f"noise_m must be in [0, 0.05) m, got {self.noise_m}")
        if not (np.isfinite(self.noise_time_constant_s) and self.noise_time_constant_s > 0):
            raise ValueError(f"noise_time_constant_s must be positive, got {self.noise_time_constant_s}")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class SyntheticOperatorConfig:
    """Everything the synthetic operator draws on; ``seed`` seeds glove noise and the FSRs."""

    hand: HumanHandModel = field(default_factory=HumanHandModel)
    glove: GloveModel = field(default_factory=GloveModel)
    fsr: FsrSensorConfig = field(default_factory=FsrSensorConfig)
    fsr_rate_hz: float = 100.0
    fsr_offset_s: float = 0.003
    seed: int = 0

    def __post_init__(self):
        if not (np.isfinite(self.fsr_rate_hz) and self.fsr_rate_hz >= 100):
            raise ValueError(f"fsr_rate_hz must be >= 100 Hz (the line protocol's rate), got {self.fsr_rate_hz}")
        if not (np.isfinite(self.fsr_offset_s) and 0 <= self.fsr_offset_s < 1):
            raise ValueError(f"fsr_offset_s must be in [0, 1) s, got {self.fsr_offset_s}")

    def to_dict(self) -> dict:
        return {"hand": self.hand.to_dict(), "glove": self.glove.to_dict(), "fsr": self.fsr.to_dict(),
                "fsr_rate_hz": self.fsr_rate_hz, "fsr_offset_s": self.fsr_offset_s, "seed": self.seed}


@dataclass(frozen=True)
class HumanStreams:
    """What the glove and FSRs produced.

    ``skeleton_t_s`` [N] s (stamp = record time of each glove sample), ``skeleton_m`` [N, 25, 3] m in the
    glove frame, ``keypoints_m`` [N, 21, 3] m in the hand frame (noise-free, for checks);
    ``fsr_t_s`` [M] s, ``fsr_counts`` [M, F] int ADC counts, ``force_n`` [M, F] N the forces behind them.
    """

    skeleton_t_s: np.ndarray
    skeleton_m: np.ndarray
    keypoints_m: np.ndarray
    fsr_t_s: np.ndarray
    fsr_counts: np.ndarray
    force_n: np.ndarray


def interpolate_rows(times_s: np.ndarray, rows: np.ndarray, query_s: np.ndarray) -> np.ndarray:
    """Rows [T, ...] sampled at ``times_s`` [T] s, linearly interpolated at ``query_s`` [N] s (held at the ends)."""
    flat = np.asarray(rows, dtype=float).reshape(len(times_s), -1)
    out = np.stack([np.interp(query_s, times_s, flat[:, j]) for j in range(flat.shape[1])], axis=1)
    return out.reshape((len(query_s),) + np.asarray(rows).shape[1:])


def correlated_noise(rng: np.random.Generator, shape: tuple[int, ...], std: float, dt_s: float,
                     time_constant_s: float) -> np.ndarray:
    """AR(1) noise along axis 0 with stationary standard deviation ``std`` and time constant (s)."""
    noise = np.zeros(shape)
    if std == 0 or shape[0] == 0:
        return noise
    a = float(np.exp(-dt_s / time_constant_s))
    innovation = std * np.sqrt(1 - a * a)
    noise[0] = rng.normal(0.0, std, shape[1:])
    for k in range(1, shape[0]):
        noise[k] = a * noise[k - 1] + rng.normal(0.0, innovation, shape[1:])
    return noise


def synthesise_operator(q_demo: np.ndarray, force_demo: np.ndarray, control_rate_hz: float, spec: HandSpec,
                        robot_keypoints: Callable[[HandSpec, np.ndarray], np.ndarray],
                        keypoints_to_skeleton: Callable[[np.ndarray], np.ndarray],
                        config: SyntheticOperatorConfig = SyntheticOperatorConfig()) -> HumanStreams:
    """The glove and FSR streams of an operator performing the demonstration (see the module docstring).

    ``q_demo`` [T, J] rad (HandSpec order), ``force_demo`` [T, F] N, both at ``control_rate_hz``;
    ``robot_keypoints(spec, q)`` -> [21, 3] m (hand frame); ``keypoints_to_skeleton(kp [21, 3])`` ->
    [25, 3] m (glove frame). Raises ValueError for wrongly shaped or non-finite inputs.
    """
    q_demo = np.asarray(q_demo, dtype=float)
    force_demo = np.asarray(force_demo, dtype=float)
    if q_demo.ndim != 2 or q_demo.shape[1] != spec.n_joints or q_demo.shape[0] < 2:
        raise ValueError(f"q_demo must be [T >= 2, {spec.n_joints}] rad, got {list(q_demo.shape)}")
    if force_demo.shape != (q_demo.shape[0], spec.n_fingers):
        raise ValueError(f"force_demo must be [{q_demo.shape[0]}, {spec.n_fingers}] N, got {list(force_demo.shape)}")
    if not (np.all(np.isfinite(q_demo)) and np.all(np.isfinite(force_demo))):
        raise ValueError("the demonstration holds non-finite joints or forces")
    if spec.n_fingers != len(FINGER_BASES):
        raise ValueError(f"the 21-keypoint layout has {len(FINGER_BASES)} fingers, hand {spec.name} has "
                         f"{spec.n_fingers}")
    glove = config.glove
    demo_t = np.arange(q_demo.shape[0]) / control_rate_hz
    duration = demo_t[-1]
    skeleton_t = np.arange(int(np.floor(duration * glove.rate_hz)) + 1) / glove.rate_hz
    q_seen = np.array([spec.clip(q) for q in interpolate_rows(demo_t, q_demo, skeleton_t - glove.latency_s)])
    flat = robot_keypoints(spec, np.zeros(spec.n_joints))
    robot = np.stack([robot_keypoints(spec, q) for q in q_seen])
    human = config.hand.human_keypoints(robot, flat)
    skeleton = np.stack([keypoints_to_skeleton(kp) for kp in human])
    glove_rng = np.random.default_rng([config.seed, 10])
    skeleton = skeleton + correlated_noise(glove_rng, skeleton.shape, glove.noise_m, 1.0 / glove.rate_hz,
                                           glove.noise_time_constant_s)

    fsr_t = config.fsr_offset_s + np.arange(int(np.floor(duration * config.fsr_rate_hz)) + 1) / config.fsr_rate_hz
    fsr_t = fsr_t[fsr_t <= duration + config.fsr_offset_s]
    force = np.maximum(interpolate_rows(demo_t, force_demo, fsr_t - config.fsr_offset_s), 0.0)
    sensor = FsrSensorModel(spec.n_fingers, config.fsr, seed=config.seed)
    counts = sensor.counts(force)
    return HumanStreams(skeleton_t_s=skeleton_t, skeleton_m=skeleton, keypoints_m=human, fsr_t_s=fsr_t,
                        fsr_counts=counts, force_n=force)


def operator_sensor(spec: HandSpec, config: SyntheticOperatorConfig = SyntheticOperatorConfig()) -> FsrSensorModel:
    """A fresh copy of the FSR model ``synthesise_operator`` uses (same seed), e.g. for a calibration run."""
    return FsrSensorModel(spec.n_fingers, config.fsr, seed=config.seed)
