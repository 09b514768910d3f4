"""Hand kinematics with Pinocchio: fingertip and frame positions and Jacobians.

Joint vectors are in HandSpec order (radians); positions are in metres in the
hand's base frame (``HandSpec.base_frame``, the URDF root) unless a method says
otherwise. Pinocchio orders joints its own way, so every call maps by name.
Frames here are Pinocchio frames: every URDF link and joint has one (a joint's
frame sits at its origin), and ``add_point_frame`` adds points fixed on a link.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from reforce_core.hand import HandSpec


class HandKinematics:
    """Forward kinematics and fingertip Jacobians of one hand (from its URDF)."""

    def __init__(self, spec: HandSpec):
        if spec.urdf_path is None:
            raise ValueError("HandSpec has no URDF path; load it with load_hand_spec()")
        self.spec = spec
        self.model = pin.buildModelFromUrdf(str(spec.urdf_path))
        self.data = self.model.createData()
        missing = [j for j in spec.joint_names if not self.model.existJointName(j)]
        if missing:
            raise ValueError(f"URDF {spec.urdf_path} lacks joints {missing}")
        # Position of each HandSpec joint inside Pinocchio's configuration / velocity vectors.
        self._q_index = np.array([self.model.joints[self.model.getJointId(j)].idx_q for j in spec.joint_names])
        self._v_index = np.array([self.model.joints[self.model.getJointId(j)].idx_v for j in spec.joint_names])
        self._tip_ids = [self.model.getFrameId(f) for f in spec.tip_frames]
        if any(fid >= self.model.nframes for fid in self._tip_ids):
            raise ValueError(f"URDF {spec.urdf_path} lacks one of the tip frames {spec.tip_frames}")
        self._frame_jacobians = np.zeros((spec.n_fingers, 6, self.model.nv))   # scratch of fingertip_jacobians

    # ------------------------------------------------------------- frames
    def frame_id(self, name: str) -> int:
        """Pinocchio id of frame ``name`` (a URDF link, a URDF joint or an added point frame)."""
        if not self.model.existFrame(name):
            raise ValueError(f"hand {self.spec.name} has no frame '{name}'")
        return self.model.getFrameId(name)

    def add_point_frame(self, name: str, anchor_frame: str, offset: np.ndarray) -> int:
        """Add a frame ``name`` rigidly attached to ``anchor_frame``, at ``offset`` (m, in the anchor
        frame's axes) from it; return its id. The point moves with the anchor's link."""
        if self.model.existFrame(name):
            raise ValueError(f"hand {self.spec.name} already has a frame '{name}'")
        anchor = self.model.frames[self.frame_id(anchor_frame)]
        placement = anchor.placement * pin.SE3(np.eye(3), np.asarray(offset, dtype=float).reshape(3))
        frame = pin.Frame(name, anchor.parentJoint, self.frame_id(anchor_frame), placement, pin.FrameType.OP_FRAME)
        frame_id = self.model.addFrame(frame)
        self.data = self.model.createData()
        return frame_id

    def fixed_frame_transform(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """``(R, t)`` of frame ``name`` in the base frame (rotation, translation m) for a frame that
        no joint moves (the palm frame, say); raise ValueError for a frame on a moving link."""
        frame = self.model.frames[self.frame_id(name)]
        if frame.parentJoint != 0:
            raise ValueError(f"frame '{name}' moves with joint {self.model.names[frame.parentJoint]}; "
                             "not a fixed frame")
        # Frames on the universe joint are placed relative to the base: their placement is absolute.
        return np.array(frame.placement.rotation), np.array(frame.placement.translation)

    def frame_positions(self, q: np.ndarray, frame_ids) -> np.ndarray:
        """Positions ``[K, 3]`` (m, base frame) of the frames ``frame_ids`` for joints ``q`` (rad)."""
        pin.framesForwardKinematics(self.model, self.data, self._pin_q(q))
        placements = self.data.oMf
        return np.array([placements[int(fid)].translation for fid in frame_ids]).reshape(-1, 3)

    def frame_positions_and_jacobians(self, q: np.ndarray, frame_ids, *,
                                      pinocchio_order: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Positions ``[K, 3]`` (m) and linear Jacobians ``[K, 3, n_joints]`` (m/rad) of the frames
        ``frame_ids``, both in the base frame, from one kinematics pass. Joints and Jacobian columns
        are in HandSpec order, or in Pinocchio's own order with ``pinocchio_order`` (no remapping:
        for solvers that iterate; see ``to_pinocchio_order``)."""
        pin_q = q if pinocchio_order else self._pin_q(q)
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, pin_q)
        world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        frame_ids = frame_ids if isinstance(frame_ids, list) else [int(fid) for fid in frame_ids]
        # Only the requested frames are placed (updateFramePlacement each), not all of the model's;
        # getFrameJacobian places its frame from the joint placements itself.
        positions = np.array([pin.updateFramePlacement(model, data, fid).translation
                              for fid in frame_ids]).reshape(-1, 3)
        jacobians = np.array([pin.getFrameJacobian(model, data, fid, world) for fid in frame_ids])
        jacobians = jacobians.reshape(-1, 6, model.nv)[:, :3]
        return positions, (jacobians if pinocchio_order else jacobians[..., self._v_index])

    @property
    def joints_in_pinocchio_order(self) -> np.ndarray:
        """For each Pinocchio configuration slot, the HandSpec index of its joint, when the hand has
        only one-coordinate joints (revolute, prismatic); ValueError otherwise."""
        if not (self.model.nq == self.model.nv == self.spec.n_joints):
            raise ValueError(f"hand {self.spec.name} has joints with several coordinates (nq={self.model.nq}, "
                             f"nv={self.model.nv}, {self.spec.n_joints} joints)")
        return np.argsort(self._q_index)

    def to_pinocchio_order(self, q: np.ndarray) -> np.ndarray:
        """Joints in HandSpec order -> Pinocchio's configuration order (one-coordinate joints)."""
        return np.asarray(q, dtype=float)[..., self.joints_in_pinocchio_order]

    def _pin_q(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.spec.n_joints,):
            raise ValueError(f"expected {self.spec.n_joints} joint angles, got shape {q.shape}")
        pin_q = np.zeros(self.model.nq)
        pin_q[self._q_index] = q
        return pin_q

    def fingertip_positions(self, q: np.ndarray) -> np.ndarray:
        """Fingertip positions ``[n_fingers, 3]`` (m, base frame) for joints ``q`` (rad)."""
        pin.framesForwardKinematics(self.model, self.data, self._pin_q(q))
        return np.array([self.data.oMf[fid].translation for fid in self._tip_ids])

    def fingertip_jacobians(self, q: np.ndarray) -> np.ndarray:
        """Linear fingertip Jacobians ``[n_fingers, 3, n_joints]`` (m/rad, base frame), HandSpec joint order."""
        pin_q = self._pin_q(q)
        pin.computeJointJacobians(self.model, self.data, pin_q)
        pin.updateFramePlacements(self.model, self.data)
        frames = self._frame_jacobians                                  # [F, 6, nv], Pinocchio's order
        for finger, fid in enumerate(self._tip_ids):
            frames[finger] = pin.getFrameJacobian(self.model, self.data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return frames[:, :3, self._v_index]

    def finger_jacobian(self, q: np.ndarray, finger: int) -> np.ndarray:
        """Jacobian ``[3, D_i]`` of finger ``finger``'s tip w.r.t. its own joints."""
        joints = list(self.spec.finger_joint_indices[finger])
        return self.fingertip_jacobians(q)[finger][:, joints]
