"""HandSim: step the XHand scene at the control rate and read joints and fingertip forces.

Joint vectors are in HandSpec order (rad); forces in finger order (N).
One ``step(q_cmd)`` holds the position set-points for one control period,
i.e. ``physics_rate_hz / control_rate_hz`` MuJoCo steps.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import mujoco
import numpy as np

from reforce_core.hand import HandSpec, facts
from reforce_core.sim.objects import ObjectParams
from reforce_core.sim.scene import OBJECT_BODY, OBJECT_SUPPORT, ScenePlacement, build_scene_xml
from reforce_core.sim.sensors import ForceSensor, ForceSensorConfig


def pad_angle_deg(contact_m: np.ndarray, link_origin_m: np.ndarray, link_direction: np.ndarray,
                  closing_axis: np.ndarray) -> float:
    """Where a contact sits around a finger link (deg): 0 on its pad (the side the link moves toward when its
    flexion joint closes), +-90 on its sides, 180 on its back. Points (m) and directions in one frame:
    ``link_direction`` from the joint toward the tip, ``closing_axis`` the flexion joint's axis (a positive
    rotation about it closes the finger)."""
    along = np.asarray(link_direction, dtype=float) / np.linalg.norm(link_direction)
    pad = np.cross(np.asarray(closing_axis, dtype=float), along)
    pad /= np.linalg.norm(pad)
    side = np.cross(along, pad)
    offset = np.asarray(contact_m, dtype=float) - np.asarray(link_origin_m, dtype=float)
    radial = offset - np.dot(offset, along) * along
    return float(np.degrees(np.arctan2(np.dot(radial, side), np.dot(radial, pad))))


@dataclass(frozen=True)
class FingerContact:
    """One contact of a finger link (``HandSim.finger_contacts``): the link and the other body's names, the normal
    force (N), and for a link moved by a flexion joint where the contact sits around it (``pad_angle_deg``: 0 pad,
    +-90 sides, 180 back; None for another link)."""

    link: str
    other: str
    force_n: float
    pad_angle_deg: float | None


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


def compile_scene(spec: HandSpec, obj: ObjectParams, placement: ScenePlacement, config: SimConfig = SimConfig(),
                  with_arm: bool = False) -> mujoco.MjModel:
    """The compiled MuJoCo model of the hand with ``obj`` at ``placement`` (what HandSim steps)."""
    return mujoco.MjModel.from_xml_string(build_scene_xml(spec, obj, placement, config.physics_dt_s,
                                                          with_arm=with_arm))


def _as_slice(addresses: np.ndarray) -> slice | np.ndarray:
    """``addresses`` as a slice when they are consecutive (indexing then gives a view), else unchanged."""
    addresses = np.asarray(addresses)
    first = int(addresses[0]) if len(addresses) else 0
    if len(addresses) and np.array_equal(addresses, np.arange(first, first + len(addresses))):
        return slice(first, first + len(addresses))
    return addresses


class HandSim:
    """The hand and one object in MuJoCo, driven by joint position commands."""

    def __init__(self, spec: HandSpec, obj: ObjectParams, placement: ScenePlacement,
                 config: SimConfig = SimConfig(), sensor_seed: int = 0, with_arm: bool = False,
                 model: mujoco.MjModel | None = None):
        """``with_arm``: mount the hand on the xArm7 (palm moved by inverse kinematics) instead of a
        mocap palm (moved directly). ``model``: ``compile_scene`` of these same arguments, to share one
        compiled model between several rollouts of one scene (a model is only read while stepping);
        compiled here when not given."""
        self.spec = spec
        self.obj = obj
        self.placement = placement
        self.config = config
        self.with_arm = with_arm
        self.model = model if model is not None else compile_scene(spec, obj, placement, config, with_arm)
        if abs(self.model.opt.timestep - config.physics_dt_s) > 1e-9:
            raise ValueError(f"the given model steps at {self.model.opt.timestep} s, the config at "
                             f"{config.physics_dt_s} s: compile it with compile_scene for this config")
        self.data = mujoco.MjData(self.model)
        self._qpos_adr = np.array([self.model.joint(j).qposadr[0] for j in spec.joint_names])
        self._qvel_adr = np.array([self.model.joint(j).dofadr[0] for j in spec.joint_names])
        self._ctrl_id = np.array([self.model.actuator(j).id for j in spec.joint_names])
        self._touch_adr = np.array([self.model.sensor(s).adr[0] for s in spec.touch_sensors])
        self._object_body = self.model.body(OBJECT_BODY).id
        self._object_qpos_adr = self.model.joint("object_free").qposadr[0]
        self._base_body = self.model.body(spec.base_frame).id
        self._mocap_id = self.model.body(spec.base_frame).mocapid[0]
        self.arm = ArmIK(self.model) if with_arm else None
        # The object's support and those of its parts (the tongs' item): released together.
        self._support_ids = [i for i in range(self.model.neq)
                             if (self.model.equality(i).name == OBJECT_SUPPORT
                                 or self.model.equality(i).name.startswith(OBJECT_SUPPORT + "_"))]
        self._support_id = self.model.equality(OBJECT_SUPPORT).id
        self._support_time_constant_s = self.model.eq_solref[self._support_ids, 0].copy()
        self.sensor = ForceSensor(config.sensor, spec.n_fingers, np.random.default_rng(sensor_seed))
        self.physics_steps = 0
        self.physics_s = 0.0       # CPU seconds spent inside mj_step (what evaluation benchmarks compare to)
        # The per-step path reads and writes through views of MjData's buffers (they never move) and
        # slices where the addresses are contiguous, as they are in the shipped scenes.
        self._substeps = config.substeps
        self._qpos, self._qvel, self._ctrl, self._sensordata = \
            self.data.qpos, self.data.qvel, self.data.ctrl, self.data.sensordata
        self._q_index, self._ctrl_index = _as_slice(self._qpos_adr), _as_slice(self._ctrl_id)
        self._touch_index = _as_slice(self._touch_adr)
        self._object_pose = self._qpos[self._object_qpos_adr:self._object_qpos_adr + 7]
        if not with_arm:   # a mocap palm; on the arm the palm is a body the arm carries
            self._palm_pos, self._palm_quat = self.data.mocap_pos[self._mocap_id], \
                self.data.mocap_quat[self._mocap_id]
        # MuJoCo resets the data itself on a bad qpos/qvel/qacc and only says so in these counters;
        # without them a diverged scene would silently restart from its initial state.
        self._divergence_warnings = tuple(self.data.warning[w] for w in (
            mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQPOS))
        self.reset()

    # ------------------------------------------------------------- control
    def reset(self, q_initial: np.ndarray | None = None) -> None:
        """Restore the initial scene with the fingers at ``q_initial`` (rad; default: all zero, clipped)."""
        mujoco.mj_resetData(self.model, self.data)
        q = self.spec.clip(np.zeros(self.spec.n_joints) if q_initial is None else np.asarray(q_initial, float))
        self.data.qpos[self._qpos_adr] = q
        self.data.ctrl[self._ctrl_id] = q
        if self.arm is not None:
            self.arm.go_home(self.data)
        self.set_object_supported(True)
        self.set_support_softness(1.0)
        mujoco.mj_forward(self.model, self.data)
        self.sensor.reset()
        self._last_reading = self.sensor.measure(self.force_true())

    def step(self, q_cmd: np.ndarray) -> None:
        """Hold position set-points ``q_cmd`` (rad, clipped to limits) for one control period."""
        q_cmd = np.asarray(q_cmd, dtype=float)
        if q_cmd.shape != (self.spec.n_joints,) or not np.isfinite(q_cmd).all():
            raise ValueError(f"q_cmd must be {self.spec.n_joints} finite joint angles")
        self.step_clipped(self.spec.clip(q_cmd))

    def step_clipped(self, q_cmd: np.ndarray) -> None:
        """``step`` for a command the caller has already checked (finite, [J]) and clipped to the
        joint limits: the batched rollout does both for all its episodes at once."""
        self._ctrl[self._ctrl_index] = q_cmd
        started = time.process_time()
        mujoco.mj_step(self.model, self.data, nstep=self._substeps)
        self.physics_s += time.process_time() - started
        self.physics_steps += self._substeps
        # A NaN or an overflow anywhere in the state makes these squared norms non-finite.
        qpos, qvel = self._qpos, self._qvel
        if not math.isfinite(float(qpos @ qpos) + float(qvel @ qvel)) or \
                any(warning.number > 0 for warning in self._divergence_warnings):
            raise SimulationUnstable(f"simulation diverged at t = {self.data.time:.3f} s")
        self._last_reading = self.sensor.measure(self._sensordata[self._touch_index])

    def set_palm_pose(self, position_m: np.ndarray, quat_wxyz: np.ndarray | None = None) -> None:
        """Send the palm (hand base) to a world pose: directly for a mocap palm; through inverse
        kinematics and the arm's position actuators when mounted on the xArm7."""
        if self.arm is not None:
            self.arm.track(self.data, self._base_body, np.asarray(position_m, dtype=float),
                           None if quat_wxyz is None else np.asarray(quat_wxyz, dtype=float))
            return
        self._palm_pos[:] = position_m
        if quat_wxyz is not None:
            self._palm_quat[:] = quat_wxyz

    def set_object_supported(self, supported: bool) -> None:
        """Hold the object (and its parts) on its support (a soft weld, like a table) or release it."""
        self.data.eq_active[self._support_ids] = 1 if supported else 0

    def set_support_softness(self, scale: float) -> None:
        """Soften the support's welds: their time constant (s) becomes ``scale`` (>= 1) times the scene's, so the
        load they carry passes to the hand over a few steps instead of at once when they are switched off
        (``reforce_core.sim.episode_script.SupportRelease``); 1 restores the scene's."""
        if not (np.isfinite(scale) and scale >= 1.0):
            raise ValueError(f"support softness scale must be a finite number >= 1, got {scale}")
        self.model.eq_solref[self._support_ids, 0] = self._support_time_constant_s * scale

    @property
    def object_supported(self) -> bool:
        return bool(self.data.eq_active[self._support_id])

    # ------------------------------------------------------------ readings
    def read_into(self, q_obs: np.ndarray, force: np.ndarray, force_true: np.ndarray, palm_pose: np.ndarray,
                  object_pose: np.ndarray) -> None:
        """Write this control step's readings into caller-owned rows, allocating nothing (the rollout
        loops' path): joints [J] rad, sensor and solver forces [F] N, palm and object poses [7]."""
        q_obs[:] = self._qpos[self._q_index]
        force[:] = self._last_reading
        force_true[:] = self._sensordata[self._touch_index]
        if self.arm is not None:
            palm_pose[:3] = self.data.xpos[self._base_body]
            palm_pose[3:] = self.data.xquat[self._base_body]
        else:
            palm_pose[:3] = self._palm_pos
            palm_pose[3:] = self._palm_quat
        object_pose[:] = self._object_pose

    def q_obs(self) -> np.ndarray:
        """Measured joint positions (rad)."""
        return self.data.qpos[self._qpos_adr].copy()

    def q_cmd(self) -> np.ndarray:
        """Current position set-points (rad)."""
        return self.data.ctrl[self._ctrl_id].copy()

    def finger_contacts(self, finger: int) -> list[FingerContact]:
        """The contacts of finger ``finger``'s links (the bodies its joints move) in the current state, for diagnosis
        (allocates). The fingertip sensor reads every contact on its distal link within the touch site, whatever
        its ``pad_angle_deg``."""
        model, data = self.model, self.data
        links = {}
        for j in self.spec.finger_joint_indices[finger]:
            joint = model.joint(self.spec.joint_names[j])
            links[int(joint.bodyid[0])] = (joint.id, bool(self.spec.flexion_mask[j]))
        found, wrench = [], np.zeros(6)
        for i in range(data.ncon):
            contact = data.contact[i]
            bodies = (int(model.geom_bodyid[contact.geom1]), int(model.geom_bodyid[contact.geom2]))
            for body, other in (bodies, bodies[::-1]):
                if body not in links:
                    continue
                mujoco.mj_contactForce(model, data, i, wrench)
                joint_id, flexion = links[body]
                angle = None
                if flexion:
                    rotation = data.xmat[body].reshape(3, 3)
                    geom = int(model.body_geomadr[body])
                    angle = pad_angle_deg(contact.pos, data.xpos[body], data.geom_xpos[geom] - data.xpos[body],
                                          rotation @ model.jnt_axis[joint_id])
                found.append(FingerContact(model.body(body).name, model.body(other).name, float(wrench[0]), angle))
        return found

    def force_true(self) -> np.ndarray:
        """Per-fingertip normal contact force from the solver (N)."""
        return self.data.sensordata[self._touch_adr].copy()

    def force(self) -> np.ndarray:
        """Per-fingertip normal force as the tactile sensor reports it (N): noise, bias, latency."""
        return self._last_reading.copy()

    def palm_pose(self) -> np.ndarray:
        """Hand base pose in the world: position (m) and quaternion (w, x, y, z)."""
        if self.arm is not None:
            return np.concatenate([self.data.xpos[self._base_body], self.data.xquat[self._base_body]])
        return np.concatenate([self.data.mocap_pos[self._mocap_id], self.data.mocap_quat[self._mocap_id]])

    def object_pose(self) -> np.ndarray:
        return self.data.qpos[self._object_qpos_adr:self._object_qpos_adr + 7].copy()

    @property
    def time_s(self) -> float:
        return float(self.data.time)


class ArmIK:
    """Damped least-squares inverse kinematics for the xArm7 joints carrying the hand."""

    def __init__(self, model: mujoco.MjModel, damping: float = 1e-3, iterations: int = 30):
        self.model = model
        self.joint_names = tuple(j.name for j in facts.XARM_JOINTS)
        self.home = np.array(facts.XARM_HOME, dtype=float)
        self._qpos_adr = np.array([model.joint(j).qposadr[0] for j in self.joint_names])
        self._dof_adr = np.array([model.joint(j).dofadr[0] for j in self.joint_names])
        self._ctrl_id = np.array([model.actuator(j).id for j in self.joint_names])
        self._lower = model.jnt_range[[model.joint(j).id for j in self.joint_names], 0]
        self._upper = model.jnt_range[[model.joint(j).id for j in self.joint_names], 1]
        self.damping = damping
        self.iterations = iterations
        self._scratch = mujoco.MjData(model)

    def go_home(self, data: mujoco.MjData) -> None:
        data.qpos[self._qpos_adr] = self.home
        data.ctrl[self._ctrl_id] = self.home

    def solve(self, data: mujoco.MjData, body: int, position: np.ndarray, quat: np.ndarray | None) -> np.ndarray:
        """Arm joint angles (rad) that put ``body`` at the target, starting from the current pose."""
        scratch = self._scratch
        scratch.qpos[:] = data.qpos
        target_rot = None
        if quat is not None:
            target_rot = np.empty(9)
            mujoco.mju_quat2Mat(target_rot, quat)
            target_rot = target_rot.reshape(3, 3)
        jacp, jacr = np.zeros((3, self.model.nv)), np.zeros((3, self.model.nv))
        for _ in range(self.iterations):
            mujoco.mj_kinematics(self.model, scratch)
            mujoco.mj_comPos(self.model, scratch)
            error = [position - scratch.xpos[body]]
            if target_rot is not None:
                current = scratch.xmat[body].reshape(3, 3)
                rot_err = target_rot @ current.T
                error.append(0.5 * np.array([rot_err[2, 1] - rot_err[1, 2], rot_err[0, 2] - rot_err[2, 0],
                                             rot_err[1, 0] - rot_err[0, 1]]))
            err = np.concatenate(error)
            if np.linalg.norm(err) < 1e-6:
                break
            mujoco.mj_jacBody(self.model, scratch, jacp, jacr, body)
            jac = np.vstack([jacp, jacr] if target_rot is not None else [jacp])[:, self._dof_adr]
            step = jac.T @ np.linalg.solve(jac @ jac.T + self.damping * np.eye(jac.shape[0]), err)
            scratch.qpos[self._qpos_adr] = np.clip(scratch.qpos[self._qpos_adr] + step, self._lower, self._upper)
        return scratch.qpos[self._qpos_adr].copy()

    def track(self, data: mujoco.MjData, body: int, position: np.ndarray, quat: np.ndarray | None) -> None:
        data.ctrl[self._ctrl_id] = self.solve(data, body, position, quat)
