"""The scene file that travels with a reference bag (``scene.json``): a simulation world as data.

Everything the simulation driver needs to re-create a demonstration's world,
written from a generator episode's ``params`` (``data.scenes``): the object, the palm and object
placement, the initial joints (by name), when the object's support is released
and how the palm is lifted (s after the first joint command), the sensor model
and seed, plus the demonstration's instantaneous fingertip forces (N, control
rate) for the error metric. No ROS here: the sim driver node and ``reforce
make-bag`` both use it.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from reforce_core.hand.spec import HandSpec
from reforce_core.sim.hand_sim import HandSim, SimConfig
from reforce_core.sim.objects import ObjectParams
from reforce_core.sim.scene import ScenePlacement
from reforce_core.trajectory import min_jerk

SCENE_FILE = "scene.json"
SCENE_FORMAT = "reforce-scene"
SCENE_VERSION = 1


# =================================================================== scene file
@dataclass(frozen=True)
class SceneDescription:
    """A simulation scene. Lengths m, angles rad, times s after the first joint command, forces N."""

    hand: str
    object: dict                       # ObjectParams.to_dict()
    palm_position_m: tuple[float, float, float]
    object_in_base_m: tuple[float, float, float]
    initial_joint_positions_rad: dict  # joint name -> rad
    release_support_after_s: float | None = None
    support_release_s: float = 0.0     # s the support takes to go once released (0: at once); see SupportRelease
    palm_lift_height_m: float = 0.0
    palm_lift_duration_s: float = 0.0
    sim_config: dict | None = None     # SimConfig.to_dict(); None: SimConfig()
    sensor_seed: int = 0
    control_rate_hz: float = 100.0
    demo_force_n: np.ndarray | None = None        # [T, F] sensor reading of the demonstration
    demo_force_true_n: np.ndarray | None = None   # [T, F] contact-solver force of the demonstration
    source: dict | None = None
    episode_params: dict | None = None

    # ---------------------------------------------------------------- builders
    def object_params(self) -> ObjectParams:
        return ObjectParams.from_dict(self.object)

    def placement(self) -> ScenePlacement:
        return ScenePlacement(tuple(self.palm_position_m), tuple(self.object_in_base_m))

    def simulation_config(self, control_rate_hz: float | None = None) -> SimConfig:
        """The SimConfig of the scene, optionally at another control rate (Hz)."""
        config = SimConfig.from_dict(self.sim_config) if self.sim_config else SimConfig()
        if control_rate_hz is not None and control_rate_hz != config.control_rate_hz:
            config = replace(config, control_rate_hz=float(control_rate_hz))
        return config

    def initial_q(self, spec: HandSpec) -> np.ndarray:
        """Initial joints [J] rad in spec order (a joint the file lacks starts at 0, clipped)."""
        unknown = set(self.initial_joint_positions_rad) - set(spec.joint_names)
        if unknown:
            raise ValueError(f"scene names joints the hand {spec.name} lacks: {', '.join(sorted(unknown))}")
        q = np.array([float(self.initial_joint_positions_rad.get(n, 0.0)) for n in spec.joint_names])
        return spec.clip(q)

    def build_sim(self, spec: HandSpec, control_rate_hz: float | None = None, sensor_seed: int | None = None) -> HandSim:
        """A HandSim of this scene, reset to the initial joints."""
        sim = HandSim(spec, self.object_params(), self.placement(), self.simulation_config(control_rate_hz),
                      sensor_seed=self.sensor_seed if sensor_seed is None else sensor_seed)
        sim.reset(self.initial_q(spec))
        return sim

    def palm_lift_m(self, seconds_after_first_command: float) -> float:
        """Palm height above its home (m): minimum-jerk rise from the support release over the lift duration."""
        if self.release_support_after_s is None or self.palm_lift_height_m == 0.0:
            return 0.0
        elapsed = seconds_after_first_command - self.release_support_after_s
        if self.palm_lift_duration_s <= 0:
            return self.palm_lift_height_m if elapsed >= 0 else 0.0
        return float(self.palm_lift_height_m * min_jerk(np.asarray(elapsed / self.palm_lift_duration_s)))

    # -------------------------------------------------------------------- I/O
    def to_dict(self) -> dict:
        def rows(arr):
            return None if arr is None else [[round(float(v), 6) for v in row] for row in np.asarray(arr)]

        return {
            "format": SCENE_FORMAT, "version": SCENE_VERSION,
            "units": "lengths m, angles rad, times s after the first joint command, forces N",
            "hand": self.hand, "object": self.object,
            "palm_position_m": list(self.palm_position_m), "object_in_base_m": list(self.object_in_base_m),
            "initial_joint_positions_rad": dict(self.initial_joint_positions_rad),
            "release_support_after_s": self.release_support_after_s,
            "support_release_s": self.support_release_s,
            "palm_lift": {"height_m": self.palm_lift_height_m, "duration_s": self.palm_lift_duration_s,
                          "starts": "at the support release"},
            "sim_config": self.sim_config, "sensor_seed": self.sensor_seed,
            "control_rate_hz": self.control_rate_hz,
            "demonstration": {"rate_hz": self.control_rate_hz, "force_n": rows(self.demo_force_n),
                              "force_true_n": rows(self.demo_force_true_n)},
            "source": self.source, "episode_params": self.episode_params,
        }

    @classmethod
    def from_dict(cls, data: dict) -> "SceneDescription":
        if data.get("format") != SCENE_FORMAT:
            raise ValueError(f"not a ReForce scene file (format {data.get('format')!r}, expected {SCENE_FORMAT!r})")
        if int(data.get("version", 0)) > SCENE_VERSION:
            raise ValueError(f"scene file version {data['version']} is newer than this reader ({SCENE_VERSION})")
        demo = data.get("demonstration") or {}
        lift = data.get("palm_lift") or {}

        def arr(key):
            return None if demo.get(key) is None else np.asarray(demo[key], dtype=float)

        release = data.get("release_support_after_s")
        try:
            support_release_s = float(data.get("support_release_s", 0.0))
        except (TypeError, ValueError):
            support_release_s = float("nan")
        if not (np.isfinite(support_release_s) and support_release_s >= 0):
            raise ValueError(f"scene file: support_release_s must be a finite number of seconds >= 0, "
                             f"got {data.get('support_release_s')!r}")
        return cls(hand=data["hand"], object=dict(data["object"]), palm_position_m=tuple(data["palm_position_m"]),
                   object_in_base_m=tuple(data["object_in_base_m"]),
                   initial_joint_positions_rad=dict(data.get("initial_joint_positions_rad") or {}),
                   release_support_after_s=None if release is None else float(release),
                   support_release_s=support_release_s,
                   palm_lift_height_m=float(lift.get("height_m", 0.0)),
                   palm_lift_duration_s=float(lift.get("duration_s", 0.0)),
                   sim_config=data.get("sim_config"), sensor_seed=int(data.get("sensor_seed", 0)),
                   control_rate_hz=float(data.get("control_rate_hz", 100.0)),
                   demo_force_n=arr("force_n"), demo_force_true_n=arr("force_true_n"),
                   source=data.get("source"), episode_params=data.get("episode_params"))

    def write(self, path: Path | str) -> Path:
        path = Path(path)
        path.write_text(json.dumps(self.to_dict(), indent=1) + "\n")
        return path


def load_scene(path: Path | str) -> SceneDescription:
    """Read a scene file; a bag directory means its ``scene.json``. Raises ValueError / FileNotFoundError."""
    path = Path(path)
    if path.is_dir():
        path = path / SCENE_FILE
    if not path.exists():
        raise FileNotFoundError(f"no scene file at {path}")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"scene file {path} is not valid JSON: {err}") from None
    return SceneDescription.from_dict(data)
