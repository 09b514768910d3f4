"""The robot hand's own 21 keypoints, in the hand frame of ``keypoints.py``.

Each finger's four keypoints (base to tip) are read off the URDF kinematic chain:

* the origins of the finger's joints, proximal to distal, leaving out joints whose role is
  ``abduction`` (the XHand index's side-bend joint sits 18 mm before its flexion joint; the human
  MCP is the flexion joint), then
* the fingertip frame (``HandSpec.tip_frames``).

A finger with fewer than four such points (the XHand middle, ring and pinky have two flexion
joints, the index two after its abduction joint) gets the missing points on its distal link,
evenly spaced between its last joint origin and its tip: the XHand's index/middle/ring/pinky
``dip`` keypoint is the midpoint of the distal link, a point fixed on that link. The XHand thumb
(bend, rota1, rota2, tip) fills ``cmc, mcp, ip, tip`` exactly. A finger with more than four points
is refused. The wrist keypoint is the palm frame's origin.

Positions are metres in the palm frame (``HandSpec.palm_frame``, the hand frame), not in the URDF
root ``base_link``; Jacobians are m/rad in the same frame, HandSpec joint order.
"""
from __future__ import annotations

import numpy as np

from reforce_core.hand import HandSpec
from reforce_core.kinematics import HandKinematics
from reforce_core.retarget.keypoints import FINGER_ORDER, KEYPOINT_NAMES, KEYPOINTS_PER_FINGER, N_KEYPOINTS, WRIST

SKIPPED_JOINT_ROLES = ("abduction",)
"""Joint roles whose origins are not keypoints (they sit beside a flexion joint on the same knuckle)."""


class RobotKeypointModel:
    """Forward kinematics of the 21 keypoints of one robot hand (own Pinocchio model copy)."""

    def __init__(self, spec: HandSpec):
        if tuple(spec.finger_names) != FINGER_ORDER:
            raise ValueError(f"hand {spec.name} fingers {spec.finger_names} do not match the keypoint layout "
                             f"{FINGER_ORDER}")
        self.spec = spec
        self.kinematics = HandKinematics(spec)          # own copy: point frames are added to its model
        rotation, translation = self.kinematics.fixed_frame_transform(spec.palm_frame)
        self.palm_rotation = rotation                   # palm axes in the base frame
        self.palm_origin = translation                  # palm origin in the base frame, m
        self.frame_ids: list[int] = [0] * N_KEYPOINTS     # Pinocchio frame id of each keypoint
        self.frame_names: list[str] = [spec.palm_frame] * N_KEYPOINTS
        self.frame_ids[WRIST] = self.kinematics.frame_id(spec.palm_frame)
        for finger, joints in enumerate(spec.finger_joint_names):
            names = [j for j, role in zip(joints, self._roles(finger)) if role not in SKIPPED_JOINT_ROLES]
            names = self._filled(finger, names + [spec.tip_frames[finger]])
            for slot, name in enumerate(names):
                keypoint = 1 + KEYPOINTS_PER_FINGER * finger + slot
                self.frame_names[keypoint] = name
                self.frame_ids[keypoint] = self.kinematics.frame_id(name)

    def _roles(self, finger: int) -> list[str]:
        return [self.spec.joint_roles[i] for i in self.spec.finger_joint_indices[finger]]

    def _filled(self, finger: int, chain: list[str]) -> list[str]:
        """``chain`` (frame names, base to tip) padded to four by points on the distal link."""
        finger_name = self.spec.finger_names[finger]
        if len(chain) > KEYPOINTS_PER_FINGER:
            raise ValueError(f"finger {finger_name} has {len(chain)} keypoint frames ({chain}); the layout holds "
                             f"{KEYPOINTS_PER_FINGER}")
        missing = KEYPOINTS_PER_FINGER - len(chain)
        if missing == 0:
            return chain
        kin = self.kinematics
        tip = chain[-1]
        last_joint = kin.frame_id(chain[-2])
        # Offset of the last joint origin from the tip, in the tip frame's axes (both on the distal link:
        # a revolute joint's origin is fixed in its child link).
        neutral = self.spec.clip(np.zeros(self.spec.n_joints))
        kin.frame_positions(neutral, [last_joint])
        joint_in_tip = kin.data.oMf[kin.frame_id(tip)].actInv(kin.data.oMf[last_joint].translation)
        added = []
        for k in range(1, missing + 1):
            fraction = k / (missing + 1)                 # of the way from the last joint origin to the tip
            slot_name = KEYPOINT_NAMES[1 + KEYPOINTS_PER_FINGER * finger + len(chain) - 1 + k - 1]
            name = f"retarget_keypoint_{slot_name}"
            kin.add_point_frame(name, tip, (1.0 - fraction) * joint_in_tip)
            added.append(name)
        return chain[:-1] + added + chain[-1:]

    # ------------------------------------------------------------- kinematics
    def to_hand_frame(self, base_positions: np.ndarray) -> np.ndarray:
        """Base-frame positions ``[..., 3]`` (m) -> palm (hand) frame."""
        return (np.asarray(base_positions) - self.palm_origin) @ self.palm_rotation

    def keypoints(self, q: np.ndarray) -> np.ndarray:
        """The 21 keypoints ``[21, 3]`` (m, hand frame) for joints ``q`` ``[n_joints]`` (rad), or
        ``[N, 21, 3]`` for ``q`` ``[N, n_joints]``."""
        q = np.asarray(q, dtype=float)
        if q.ndim == 2:
            return np.stack([self.keypoints(row) for row in q])
        return self.to_hand_frame(self.kinematics.frame_positions(q, self.frame_ids))

    def positions_and_jacobians(self, q: np.ndarray, keypoint_indices) -> tuple[np.ndarray, np.ndarray]:
        """Positions ``[K, 3]`` (m) and Jacobians ``[K, 3, n_joints]`` (m/rad) of the keypoints
        ``keypoint_indices``, in the hand frame, from one kinematics pass."""
        frame_ids = [self.frame_ids[k] for k in keypoint_indices]
        positions, jacobians = self.kinematics.frame_positions_and_jacobians(q, frame_ids)
        rotation_t = self.palm_rotation.T
        return self.to_hand_frame(positions), np.einsum("ij,kjn->kin", rotation_t, jacobians)


_MODELS: dict[tuple[str, str], RobotKeypointModel] = {}


def keypoint_model(spec_or_kinematics: HandSpec | HandKinematics) -> RobotKeypointModel:
    """A cached RobotKeypointModel for a HandSpec (or a HandKinematics' spec)."""
    spec = spec_or_kinematics.spec if isinstance(spec_or_kinematics, HandKinematics) else spec_or_kinematics
    key = (spec.hash, str(spec.urdf_path))
    if key not in _MODELS:
        _MODELS[key] = RobotKeypointModel(spec)
    return _MODELS[key]


def robot_keypoints(spec_or_kinematics: HandSpec | HandKinematics, q: np.ndarray) -> np.ndarray:
    """The robot's own 21 keypoints (m, hand frame) at joints ``q`` (rad, HandSpec order):
    ``[n_joints] -> [21, 3]`` or ``[N, n_joints] -> [N, 21, 3]``. See the module docstring for
    how joint origins and fingertips fill the layout."""
    return keypoint_model(spec_or_kinematics).keypoints(q)
