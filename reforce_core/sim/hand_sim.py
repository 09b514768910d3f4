"""HandSim: step the XHand scene at the control rate and read joints and fingertip forces.

Joint vectors are in HandSpec order (rad); forces in finger order (N).
One ``step(q_cmd)`` holds the position set-points for one control period,
i.e. ``physics_rate_hz / control_rate_hz`` MuJoCo steps.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import mujoco
import numpy as np

from reforce_core.hand import HandSpec
from reforce_core.sim.objects import ObjectParams
from reforce_core.sim.scene import OBJECT_BODY, OBJECT_SUPPORT, ScenePlacement, build_scene_xml
from reforce_core.sim.sensors import ForceSensor, ForceSensorConfig


class SimulationUnstable(RuntimeError):
    """The physics diverged (non-finite state or bad accelerations)."""


@dataclass(frozen=True)
class SimConfig:
    """Rates (Hz) and the force sensor model."""

    control_rate_hz: float = 100.0
    physics_rate_hz: float = 500.0
    sensor: ForceSensorConfig = field(default_factory=ForceSensorConfig)

    def __post_init__(self):
        if self.control_rate_hz <= 0:
            raise ValueError(f"control_rate_hz must be positive, got {self.control_rate_hz}")
        if self.physics_rate_hz < self.control_rate_hz:
            raise ValueError("physics_rate_hz must be at least control_rate_hz")
        ratio = self.physics_rate_hz / self.control_rate_hz
        if abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(f"physics_rate_hz ({self.physics_rate_hz}) must be a whole multiple of "
                             f"control_rate_hz ({self.control_rate_hz}): the physics step must divide the control period")

    @property
    def substeps(self) -> int:
        return int(round(self.physics_rate_hz / self.control_rate_hz))

    @property
    def control_dt_s(self) -> float:
        return 1.0 / self.control_rate_hz

    @property
    def physics_dt_s(self) -> float:
        return 1.0 / self.physics_rate_hz

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "SimConfig":
        return cls(data["control_rate_hz"], data["physics_rate_hz"], ForceSensorConfig(**data["sensor"]))


class HandSim:
    """The hand and one object in MuJoCo, driven by joint position commands."""

    def __init__(self, spec: HandSpec, obj: ObjectParams, placement: ScenePlacement,
                 config: SimConfig = SimConfig(), sensor_seed: int = 0):
        self.spec = spec
        self.obj = obj
        self.placement = placement
        self.config = config
        self.model = mujoco.MjModel.from_xml_string(build_scene_xml(spec, obj, placement, config.physics_dt_s))
        self.data = mujoco.MjData(self.model)
        self._qpos_adr = np.array([self.model.joint(j).qposadr[0] for j in spec.joint_names])
        self._qvel_adr = np.array([self.model.joint(j).dofadr[0] for j in spec.joint_names])
        self._ctrl_id = np.array([self.model.actuator(j).id for j in spec.joint_names])
        self._touch_adr = np.array([self.model.sensor(s).adr[0] for s in spec.touch_sensors])
        self._object_body = self.model.body(OBJECT_BODY).id
        self._object_qpos_adr = self.model.joint("object_free").qposadr[0]
        self._mocap_id = self.model.body(spec.base_frame).mocapid[0]
        self._support_id = self.model.equality(OBJECT_SUPPORT).id
        self.sensor = ForceSensor(config.sensor, spec.n_fingers, np.random.default_rng(sensor_seed))
        self.physics_steps = 0
        self.reset()

    # ------------------------------------------------------------- control
    def reset(self, q_initial: np.ndarray | None = None) -> None:
        """Restore the initial scene with the fingers at ``q_initial`` (rad; default: all zero, clipped)."""
        mujoco.mj_resetData(self.model, self.data)
        q = self.spec.clip(np.zeros(self.spec.n_joints) if q_initial is None else np.asarray(q_initial, float))
        self.data.qpos[self._qpos_adr] = q
        self.data.ctrl[self._ctrl_id] = q
        self.set_object_supported(True)
        mujoco.mj_forward(self.model, self.data)
        self.sensor.reset()
        self._last_reading = self.sensor.measure(self.force_true())

    def step(self, q_cmd: np.ndarray) -> None:
        """Hold position set-points ``q_cmd`` (rad, clipped to limits) for one control period."""
        q_cmd = np.asarray(q_cmd, dtype=float)
        if q_cmd.shape != (self.spec.n_joints,) or not np.all(np.isfinite(q_cmd)):
            raise ValueError(f"q_cmd must be {self.spec.n_joints} finite joint angles")
        self.data.ctrl[self._ctrl_id] = self.spec.clip(q_cmd)
        mujoco.mj_step(self.model, self.data, nstep=self.config.substeps)
        self.physics_steps += self.config.substeps
        if not (np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel))) or \
                self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0:
            raise SimulationUnstable(f"simulation diverged at t = {self.data.time:.3f} s")
        self._last_reading = self.sensor.measure(self.force_true())

    def set_palm_pose(self, position_m: np.ndarray, quat_wxyz: np.ndarray | None = None) -> None:
        """Move the mocap-driven palm (hand base) to a world pose."""
        self.data.mocap_pos[self._mocap_id] = position_m
        if quat_wxyz is not None:
            self.data.mocap_quat[self._mocap_id] = quat_wxyz

    def set_object_supported(self, supported: bool) -> None:
        """Hold the object on its support (a soft weld, like a table) or release it to the grasp."""
        self.data.eq_active[self._support_id] = 1 if supported else 0

    @property
    def object_supported(self) -> bool:
        return bool(self.data.eq_active[self._support_id])

    # ------------------------------------------------------------ readings
    def q_obs(self) -> np.ndarray:
        """Measured joint positions (rad)."""
        return self.data.qpos[self._qpos_adr].copy()

    def q_cmd(self) -> np.ndarray:
        """Current position set-points (rad)."""
        return self.data.ctrl[self._ctrl_id].copy()

    def force_true(self) -> np.ndarray:
        """Per-fingertip normal contact force from the solver (N)."""
        return self.data.sensordata[self._touch_adr].copy()

    def force(self) -> np.ndarray:
        """Per-fingertip normal force as the tactile sensor reports it (N): noise, bias, latency."""
        return self._last_reading.copy()

    def palm_pose(self) -> np.ndarray:
        return np.concatenate([self.data.mocap_pos[self._mocap_id], self.data.mocap_quat[self._mocap_id]])

    def object_pose(self) -> np.ndarray:
        return self.data.qpos[self._object_qpos_adr:self._object_qpos_adr + 7].copy()

    @property
    def time_s(self) -> float:
        return float(self.data.time)
