"""A glove's hand skeleton (Manus, 25 nodes) <-> the 21 hand keypoints of ``reforce_core.retarget.keypoints``.

The Manus skeleton (as the community Manus ROS 2 publisher sends it, one
``geometry_msgs/Pose`` per node) has 25 nodes::

     0 wrist
     1 thumb_metacarpal   2 thumb_proximal   3 thumb_distal   4 thumb_tip
     5 index_metacarpal   6 index_proximal   7 index_intermediate   8 index_distal   9 index_tip
    10-14 middle (same five), 15-19 ring, 20-24 pinky

A node sits at the joint where its bone starts, so the thumb's metacarpal node
is its CMC joint and the index's proximal node is its MCP joint. The default
25 -> 21 mapping (``DEFAULT_MANUS_TO_KEYPOINTS``) keeps the wrist, the thumb's
four nodes and the last four nodes of every other finger (the metacarpal nodes
5, 10, 15, 20 lie inside the palm and have no MediaPipe counterpart).

The conversion, in this order (all positions metres):

1. translate so that the wrist node (the node mapped to keypoint 0) is the origin;
2. optionally express the points in the wrist node's own frame (``wrist_rotation``,
   for publishers that send world-frame skeletons);
3. ``frame_change``: the glove frame -> a right-handed frame. The default is the
   Unity-style left-handed frame (x right, y up, z forward) -> the ROS
   right-handed frame (x forward, y left, z up): ``[[0,0,1],[-1,0,0],[0,1,0]]``
   (det -1). Use the identity for a publisher that is already right-handed;
4. ``operator_to_hand_rotation``: that right-handed glove wrist frame -> the hand
   frame (+x radial, +y volar, +z proximal). The default assumes the ROS-style glove
   wrist frame of a right hand has +x along the fingers, +y to the thumb side and
   +z out of the back of the hand: ``[[0,1,0],[0,0,-1],[-1,0,0]]``.

The result is checked: the right size, finite, a plausible size in metres, and
the palm's chirality. In the right-handed hand frame the palm triangle of a right
hand winds one way: ``((index_mcp - wrist) x (pinky_mcp - wrist)) . y > 0`` (y is
volar); a left hand gives a negative value. A left hand fed to a right-hand config
(or the reverse) is refused with ``GloveSkeletonError(reason="wrong_hand")``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from reforce_core.retarget.keypoints import KEYPOINT_NAMES, N_KEYPOINTS, WRIST

N_MANUS_NODES = 25
MANUS_NODE_NAMES: tuple[str, ...] = ("wrist",) + ("thumb_metacarpal", "thumb_proximal", "thumb_distal", "thumb_tip") + tuple(
    f"{finger}_{bone}"
    for finger in ("index", "middle", "ring", "pinky")
    for bone in ("metacarpal", "proximal", "intermediate", "distal", "tip")
)
"""The 25 Manus skeleton nodes, in the publisher's order."""
MANUS_WRIST = 0
MANUS_FINGER_CHAINS: tuple[tuple[int, ...], ...] = ((1, 2, 3, 4),) + tuple(
    tuple(range(5 + 5 * i, 10 + 5 * i)) for i in range(4)
)
"""Each finger's Manus nodes from the wrist outwards (thumb, index, middle, ring, pinky)."""

DEFAULT_MANUS_TO_KEYPOINTS: tuple[int, ...] = (0, 1, 2, 3, 4, 6, 7, 8, 9, 11, 12, 13, 14, 16, 17, 18, 19, 21, 22, 23, 24)
"""For each of the 21 keypoints (MediaPipe order), the Manus node it is read from."""

UNITY_TO_ROS_FRAME_CHANGE: tuple[tuple[float, ...], ...] = ((0.0, 0.0, 1.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
"""Left-handed (x right, y up, z forward) -> right-handed (x forward, y left, z up); det -1."""
DEFAULT_OPERATOR_TO_HAND_ROTATION: tuple[tuple[float, ...], ...] = ((0.0, 1.0, 0.0), (0.0, 0.0, -1.0), (-1.0, 0.0, 0.0))
"""Glove wrist frame (x along the fingers, y thumb side, z dorsal) -> hand frame (x radial, y volar, z proximal)."""

INDEX_MCP = KEYPOINT_NAMES.index("index_mcp")
PINKY_MCP = KEYPOINT_NAMES.index("pinky_mcp")
VOLAR_AXIS = np.array([0.0, 1.0, 0.0])
"""The hand frame's palm normal (volar, out of the palm)."""
HANDS = ("right", "left")

# Reasons a skeleton is refused (GloveSkeletonError.reason).
WRONG_SIZE = "wrong_size"
NON_FINITE = "non_finite"
WRONG_HAND = "wrong_hand"
DEGENERATE_PALM = "degenerate_palm"
MISALIGNED = "misaligned"
IMPLAUSIBLE_SIZE = "implausible_size"
SKELETON_REJECT_REASONS = frozenset({WRONG_SIZE, NON_FINITE, WRONG_HAND, DEGENERATE_PALM, MISALIGNED, IMPLAUSIBLE_SIZE})

_MIN_PALM_SINE = 0.05
"""Below this sine of the index-MCP/pinky-MCP angle at the wrist the palm's chirality is undefined."""
_MIN_NORMAL_COSINE = 0.3
"""Palm-triangle normal vs the volar axis: below this |cosine| the frame rotation is wrong, not the hand."""


class GloveSkeletonError(ValueError):
    """A glove skeleton cannot be turned into hand keypoints; ``reason`` is one of ``SKELETON_REJECT_REASONS``."""

    def __init__(self, reason: str, detail: str):
        if reason not in SKELETON_REJECT_REASONS:
            raise ValueError(f"unknown skeleton rejection reason {reason!r}")
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


def _matrix(value, name: str) -> np.ndarray:
    m = np.array(value, dtype=np.float64)
    if m.size == 9:
        m = m.reshape(3, 3)
    if m.shape != (3, 3) or not np.all(np.isfinite(m)):
        raise ValueError(f"{name} must be a finite 3x3 matrix (or 9 values, row-major), got shape {list(np.shape(value))}")
    if not np.allclose(m @ m.T, np.eye(3), atol=1e-6):
        raise ValueError(f"{name} must be orthonormal (M M^T = I), got {m.tolist()}")
    return m


@dataclass(frozen=True)
class GloveSkeletonConfig:
    """How a 25-node glove skeleton becomes 21 hand keypoints (validated on construction).

    ``manus_to_keypoints``: 21 distinct Manus node indices, one per keypoint.
    ``frame_change``: 3x3 orthonormal, glove frame -> right-handed (det -1 for a
    left-handed glove, +1 for one already right-handed). ``operator_to_hand_rotation``:
    3x3 proper rotation (det +1), right-handed glove wrist frame -> hand frame.
    ``expected_hand``: "right" or "left"; a skeleton of the other hand is refused.
    ``min_hand_extent_m`` / ``max_hand_extent_m``: the farthest keypoint from the
    wrist must lie in this range, m (catches millimetres or centimetres).
    Matrices are stored as row-major tuples; ``frame_change_matrix`` etc. give arrays.
    """

    manus_to_keypoints: tuple[int, ...] = DEFAULT_MANUS_TO_KEYPOINTS
    frame_change: tuple[tuple[float, ...], ...] = UNITY_TO_ROS_FRAME_CHANGE
    operator_to_hand_rotation: tuple[tuple[float, ...], ...] = DEFAULT_OPERATOR_TO_HAND_ROTATION
    expected_hand: str = "right"
    min_hand_extent_m: float = 0.03
    max_hand_extent_m: float = 0.40
    _rotation: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        mapping = tuple(int(i) for i in self.manus_to_keypoints)
        if len(mapping) != N_KEYPOINTS:
            raise ValueError(f"manus_to_keypoints needs {N_KEYPOINTS} node indices, got {len(mapping)}")
        if any(not 0 <= i < N_MANUS_NODES for i in mapping):
            raise ValueError(f"manus_to_keypoints indices must be in 0..{N_MANUS_NODES - 1}, got {list(mapping)}")
        if len(set(mapping)) != N_KEYPOINTS:
            raise ValueError(f"manus_to_keypoints indices must be distinct, got {list(mapping)}")
        frame_change = _matrix(self.frame_change, "frame_change")
        rotation = _matrix(self.operator_to_hand_rotation, "operator_to_hand_rotation")
        if np.linalg.det(rotation) < 0:
            raise ValueError("operator_to_hand_rotation must be a proper rotation (det +1); "
                             "put a handedness change in frame_change")
        if self.expected_hand not in HANDS:
            raise ValueError(f"expected_hand must be one of {HANDS}, got {self.expected_hand!r}")
        if not 0.0 < self.min_hand_extent_m < self.max_hand_extent_m:
            raise ValueError(f"need 0 < min_hand_extent_m < max_hand_extent_m, got {self.min_hand_extent_m}, "
                             f"{self.max_hand_extent_m}")
        object.__setattr__(self, "manus_to_keypoints", mapping)
        object.__setattr__(self, "frame_change", tuple(tuple(r) for r in frame_change.tolist()))
        object.__setattr__(self, "operator_to_hand_rotation", tuple(tuple(r) for r in rotation.tolist()))
        object.__setattr__(self, "_rotation", rotation @ frame_change)

    @property
    def frame_change_matrix(self) -> np.ndarray:
        return np.array(self.frame_change)

    @property
    def operator_to_hand_matrix(self) -> np.ndarray:
        return np.array(self.operator_to_hand_rotation)

    @property
    def glove_to_hand(self) -> np.ndarray:
        """The whole linear map, glove frame -> hand frame: ``operator_to_hand_rotation @ frame_change``."""
        return self._rotation.copy()


def palm_chirality(keypoints: np.ndarray) -> float:
    """The signed palm winding of hand-frame keypoints [21,3]: the cosine between
    ``(index_mcp - wrist) x (pinky_mcp - wrist)`` and the volar axis (+y).

    Positive for a right hand, negative for a left hand; NaN when the palm
    triangle is degenerate (the two MCPs in line with the wrist).
    """
    to_index = keypoints[INDEX_MCP] - keypoints[WRIST]
    to_pinky = keypoints[PINKY_MCP] - keypoints[WRIST]
    normal = np.cross(to_index, to_pinky)
    scale = np.linalg.norm(to_index) * np.linalg.norm(to_pinky)
    if scale == 0.0 or np.linalg.norm(normal) < _MIN_PALM_SINE * scale:
        return float("nan")
    return float(normal @ VOLAR_AXIS / np.linalg.norm(normal))


def _check_positions(positions) -> np.ndarray:
    array = np.asarray(positions, dtype=np.float64)
    if array.shape != (N_MANUS_NODES, 3):
        raise GloveSkeletonError(WRONG_SIZE, f"glove skeleton has shape {list(array.shape)}, expected [{N_MANUS_NODES}, 3]")
    bad = ~np.all(np.isfinite(array), axis=1)
    if np.any(bad):
        names = [MANUS_NODE_NAMES[i] for i in np.flatnonzero(bad)]
        raise GloveSkeletonError(NON_FINITE, f"glove skeleton node positions are not finite: {', '.join(names)}")
    return array


def skeleton_to_keypoints(positions, config: GloveSkeletonConfig, wrist_rotation=None) -> np.ndarray:
    """Hand keypoints [21,3] (m, hand frame, wrist at the origin) from glove node positions [25,3] (m).

    ``wrist_rotation``: optional 3x3 rotation of the wrist node in the frame of
    ``positions`` (for world-frame skeletons); the points are first expressed
    in the wrist node's frame. Raises ``GloveSkeletonError`` naming the fault:
    wrong size, NaN/inf, implausible size (not metres), a degenerate or
    misaligned palm, or the other hand than ``config.expected_hand``.
    """
    array = _check_positions(positions)
    mapped = array[list(config.manus_to_keypoints)]
    local = mapped - mapped[WRIST]
    if wrist_rotation is not None:
        r = np.asarray(wrist_rotation, dtype=np.float64)
        if r.shape != (3, 3) or not np.all(np.isfinite(r)):
            raise GloveSkeletonError(NON_FINITE, "wrist orientation is not a finite 3x3 rotation")
        local = local @ r  # rows: R^T p
    keypoints = local @ config.glove_to_hand.T
    extent = float(np.max(np.linalg.norm(keypoints, axis=1)))
    if not config.min_hand_extent_m <= extent <= config.max_hand_extent_m:
        raise GloveSkeletonError(
            IMPLAUSIBLE_SIZE,
            f"farthest keypoint is {extent:.4g} from the wrist, expected {config.min_hand_extent_m}.."
            f"{config.max_hand_extent_m} m (are positions in metres?)",
        )
    chirality = palm_chirality(keypoints)
    if np.isnan(chirality):
        raise GloveSkeletonError(DEGENERATE_PALM, "index and pinky MCP are in line with the wrist; hand cannot be told")
    if abs(chirality) < _MIN_NORMAL_COSINE:
        raise GloveSkeletonError(
            MISALIGNED,
            f"palm normal is {np.degrees(np.arccos(abs(chirality))):.0f} deg off the hand frame's volar axis "
            "(check frame_change / operator_to_hand_rotation, or a world-frame skeleton without wrist_rotation)",
        )
    seen = "right" if chirality > 0 else "left"
    if seen != config.expected_hand:
        raise GloveSkeletonError(
            WRONG_HAND,
            f"skeleton is a {seen} hand (palm winding {chirality:+.2f}) but the config expects a {config.expected_hand} "
            "hand; set expected_hand or use the other glove",
        )
    return keypoints


def keypoints_to_skeleton(keypoints, config: GloveSkeletonConfig) -> np.ndarray:
    """Glove node positions [25,3] (m, glove frame, wrist at the origin) from hand keypoints [21,3] (m).

    The exact inverse of ``skeleton_to_keypoints`` on the 21 mapped nodes. A node
    the mapping leaves out (by default the four metacarpals of index..pinky) is
    placed on the straight line between its nearest mapped neighbours along its
    finger chain (the wrist counts as every chain's root), in proportion to its
    position in the chain; past the last mapped node it repeats that node.
    """
    array = np.asarray(keypoints, dtype=np.float64)
    if array.shape != (N_KEYPOINTS, 3):
        raise ValueError(f"hand keypoints must have shape [{N_KEYPOINTS}, 3], got {list(array.shape)}")
    if not np.all(np.isfinite(array)):
        raise ValueError("hand keypoints contain NaN or infinite values")
    glove = (array - array[WRIST]) @ config.glove_to_hand  # rows: M^-1 p, M orthonormal
    positions = np.full((N_MANUS_NODES, 3), np.nan)
    positions[list(config.manus_to_keypoints)] = glove
    if np.isnan(positions[MANUS_WRIST, 0]):
        positions[MANUS_WRIST] = 0.0
    for chain in MANUS_FINGER_CHAINS:
        nodes = (MANUS_WRIST,) + chain
        known = [k for k, node in enumerate(nodes) if not np.isnan(positions[node, 0])]
        for k, node in enumerate(nodes):
            if not np.isnan(positions[node, 0]):
                continue
            before = max(j for j in known if j < k)
            after = [j for j in known if j > k]
            if not after:
                positions[node] = positions[nodes[before]]
                continue
            nxt = min(after)
            t = (k - before) / (nxt - before)
            positions[node] = (1 - t) * positions[nodes[before]] + t * positions[nodes[nxt]]
    return positions


def quaternion_xyzw_to_matrix(quaternion_xyzw) -> np.ndarray:
    """3x3 rotation matrix of a unit quaternion (x, y, z, w), the ROS order; normalised first."""
    x, y, z, w = np.asarray(quaternion_xyzw, dtype=np.float64) / np.linalg.norm(quaternion_xyzw)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quaternion_xyzw(rotation) -> np.ndarray:
    """Unit quaternion (x, y, z, w) with w >= 0 of a 3x3 rotation matrix."""
    m = np.asarray(rotation, dtype=np.float64)
    trace = np.trace(m)
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0, 0.0, 0.0, (m[k, j] - m[j, k]) / s]
        q[i] = 0.25 * s
        q[j] = (m[j, i] + m[i, j]) / s
        q[k] = (m[k, i] + m[i, k]) / s
    q = np.array(q)
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def wrist_pose_right_handed(position, quaternion_xyzw, config: GloveSkeletonConfig) -> tuple[np.ndarray, np.ndarray]:
    """The glove's wrist pose (position m, unit quaternion xyzw, in the glove frame) after ``config.frame_change``:
    position ``M p`` and rotation ``M R M^T`` (a proper rotation also when M is a reflection). Returns
    (position [3] m, quaternion [4] xyzw) in the right-handed glove frame, for the arm."""
    change = config.frame_change_matrix
    rotation = change @ quaternion_xyzw_to_matrix(quaternion_xyzw) @ change.T
    return change @ np.asarray(position, dtype=np.float64), matrix_to_quaternion_xyzw(rotation)


@dataclass(frozen=True)
class GloveHandSample:
    """What glove_node publishes of one skeleton: ``keypoints`` [21,3] m (hand frame) and the wrist pose
    (``wrist_position`` [3] m, ``wrist_orientation_xyzw`` [4]) in the right-handed glove frame."""

    keypoints: np.ndarray
    wrist_position: np.ndarray
    wrist_orientation_xyzw: np.ndarray


def glove_sample_to_hand(positions, wrist_orientation_xyzw, config: GloveSkeletonConfig,
                         skeleton_in_wrist_frame: bool = True) -> GloveHandSample:
    """One glove skeleton (node positions [25,3] m, the wrist node's unit quaternion xyzw) -> keypoints and wrist pose.

    ``skeleton_in_wrist_frame``: the publisher sends positions in the wrist node's frame
    (the Manus raw skeleton); False: in a world frame, so they are first expressed in
    the wrist node's frame with its orientation. Raises ``GloveSkeletonError`` as
    ``skeleton_to_keypoints`` does.
    """
    array = _check_positions(positions)
    quaternion = np.asarray(wrist_orientation_xyzw, dtype=np.float64)
    if quaternion.shape != (4,) or not np.all(np.isfinite(quaternion)) or not np.linalg.norm(quaternion) > 0:
        raise GloveSkeletonError(NON_FINITE, f"wrist orientation is not a finite quaternion: {quaternion.tolist()}")
    rotation = None if skeleton_in_wrist_frame else quaternion_xyzw_to_matrix(quaternion)
    keypoints = skeleton_to_keypoints(array, config, wrist_rotation=rotation)
    position, orientation = wrist_pose_right_handed(array[MANUS_WRIST], quaternion, config)
    return GloveHandSample(keypoints, position, orientation)
