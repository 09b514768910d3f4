"""The hold metric: whether a grasp kept its object while the support was gone and the palm lifted.

The generator records it with every episode (``params["hold_result"]``) and the evaluation scores
every rollout with it. Lengths in m, times in s.
"""
from __future__ import annotations

import numpy as np

HOLD_SLIP_LIMIT_M = 0.02


def hold_result(object_pose: np.ndarray, palm_pose: np.ndarray, timeline_s: dict, control_rate_hz: float,
                slip_limit_m: float = HOLD_SLIP_LIMIT_M) -> dict:
    """Did the object stay in the hand through the hold? Its displacement relative to the palm (m)
    from the moment its support is removed (hold start) to the end of the hold."""
    rel = object_pose[:, :3] - palm_pose[:, :3]
    start = min(int(round(timeline_s["squeeze_end"] * control_rate_hz)), len(rel) - 1)
    end = min(int(round(timeline_s["hold_end"] * control_rate_hz)), len(rel) - 1)
    slip = float(np.linalg.norm(rel[end] - rel[start]))
    return {"object_slip_m": slip, "slip_limit_m": slip_limit_m, "held": slip < slip_limit_m}
