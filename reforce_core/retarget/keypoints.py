"""The 21-keypoint human hand layout every glove, tracker and retargeter here exchanges.

Order: MediaPipe Hands / MANO-21 - the wrist, then four points per finger from thumb to
pinky, each finger from its base to its tip::

    0 wrist
    1 thumb_cmc    2 thumb_mcp    3 thumb_ip     4 thumb_tip
    5 index_mcp    6 index_pip    7 index_dip    8 index_tip
    9 middle_mcp  10 middle_pip  11 middle_dip  12 middle_tip
   13 ring_mcp    14 ring_pip    15 ring_dip    16 ring_tip
   17 pinky_mcp   18 pinky_pip   19 pinky_dip   20 pinky_tip

Keypoints are an array ``[21, 3]`` (or ``[..., 21, 3]`` for a batch), float64, metres, in the
**hand frame**, which is the XHand palm frame (``right_hand_link``) convention:

* origin at the wrist keypoint;
* +x radial, across the palm towards the thumb and index side (right hand);
* +y volar, out of the palm (the side the fingers curl to);
* +z proximal, towards the forearm, so the extended fingers point along -z.

An operator frame (a glove's, MediaPipe's world landmarks, MANO's) is mapped onto this one by
a rotation that the retargeting config documents; nothing else rotates keypoints.
"""
from __future__ import annotations

import numpy as np

N_KEYPOINTS = 21
FINGER_ORDER = ("thumb", "index", "middle", "ring", "pinky")
"""Finger order of the keypoints, the same as the HandSpec's finger groups."""
KEYPOINTS_PER_FINGER = 4

WRIST = 0
KEYPOINT_NAMES: tuple[str, ...] = ("wrist",) + tuple(
    f"{finger}_{part}"
    for finger, parts in (
        ("thumb", ("cmc", "mcp", "ip", "tip")),
        ("index", ("mcp", "pip", "dip", "tip")),
        ("middle", ("mcp", "pip", "dip", "tip")),
        ("ring", ("mcp", "pip", "dip", "tip")),
        ("pinky", ("mcp", "pip", "dip", "tip")),
    )
    for part in parts
)
FINGER_KEYPOINTS: dict[str, tuple[int, ...]] = {
    finger: tuple(range(1 + KEYPOINTS_PER_FINGER * i, 1 + KEYPOINTS_PER_FINGER * (i + 1)))
    for i, finger in enumerate(FINGER_ORDER)
}
"""Each finger's keypoint indices, base to tip."""
FINGERTIPS: tuple[int, ...] = tuple(FINGER_KEYPOINTS[f][-1] for f in FINGER_ORDER)
"""Indices of the five fingertips, in finger order."""
FINGER_BASES: tuple[int, ...] = tuple(FINGER_KEYPOINTS[f][0] for f in FINGER_ORDER)
"""Indices of each finger's base keypoint (thumb CMC, the other fingers' MCP), in finger order."""


def check_keypoints(keypoints: np.ndarray, *, batched: bool = False) -> np.ndarray:
    """Return ``keypoints`` as float64 after checking shape ``[21, 3]`` (``[N, 21, 3]`` when
    ``batched``) and finite values (metres); raise ValueError saying what is wrong."""
    array = np.asarray(keypoints, dtype=float)
    expected = (N_KEYPOINTS, 3)
    if (batched and (array.ndim != 3 or array.shape[1:] != expected)) or (not batched and array.shape != expected):
        want = f"[N, {N_KEYPOINTS}, 3]" if batched else f"[{N_KEYPOINTS}, 3]"
        raise ValueError(f"hand keypoints must have shape {want}, got {list(array.shape)}")
    if not np.all(np.isfinite(array)):
        raise ValueError("hand keypoints contain NaN or infinite values")
    return array
