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
    start, end = hold_window(timeline_s, control_rate_hz, len(rel))
    return hold_from_displacement(rel[start], rel[end], slip_limit_m)


def hold_window(timeline_s: dict, control_rate_hz: float, n_steps: int) -> tuple[int, int]:
    """(start, end) control steps of the hold in an episode of ``n_steps``: the hold start
    (``timeline_s["squeeze_end"]``, s) and end (``"hold_end"``), each cut to the last step."""
    start = min(int(round(timeline_s["squeeze_end"] * control_rate_hz)), n_steps - 1)
    end = min(int(round(timeline_s["hold_end"] * control_rate_hz)), n_steps - 1)
    return start, end


def hold_from_displacement(relative_at_start: np.ndarray, relative_at_end: np.ndarray,
                           slip_limit_m: float = HOLD_SLIP_LIMIT_M) -> dict:
    """``hold_result``'s dict from the object's position relative to the palm [3] m at the hold's start and end."""
    slip = float(np.linalg.norm(np.asarray(relative_at_end) - np.asarray(relative_at_start)))
    return {"object_slip_m": slip, "slip_limit_m": slip_limit_m, "held": slip < slip_limit_m}
