"""A human demonstration (glove skeleton + FSR counts) -> the reference (q*, F*) on the control clock,
offline, the way the live graph makes it.

The live chain is glove_node (skeleton -> 21 hand keypoints, ``human.glove_skeleton``), fsr_node
(counts -> N, ``human.fsr_calibration``) and retarget_node (``human.teleop_reference.TeleopReference``:
retarget each keypoint frame when it arrives, hold the newest force, publish at the control rate,
hold on stale input). Here the same functions run on the recorded streams: every skeleton is fed at
its header stamp and every FSR sample at its record time, in time order, and the reference is read
at each tick of the control clock (100 Hz) from the first tick at which both have arrived. So a
translated human bag sees the reference retarget_node would have published at those instants.
Times ns since the epoch; q* rad, F* N.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reforce_core.bags.align import NS_PER_S, control_clock
from reforce_core.hand.spec import HandSpec
from reforce_core.human.fsr_calibration import FsrCalibration
from reforce_core.human.glove_skeleton import GloveSkeletonConfig, GloveSkeletonError, glove_sample_to_hand
from reforce_core.human.teleop_reference import TeleopReference, TeleopReferenceConfig
from reforce_core.retarget.config import RetargetConfig

IDENTITY_QUATERNION_XYZW = (0.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True)
class HumanReference:
    """``clock_ns`` [T] ticks (ns), ``q_ref`` [T, J] rad, ``force_ref`` [T, F] N; ``dropped_skeletons`` frames the
    glove conversion or the retargeter refused; ``held_ticks`` ticks that held the last reference (stale input)."""

    clock_ns: np.ndarray
    q_ref: np.ndarray
    force_ref: np.ndarray
    dropped_skeletons: int
    held_ticks: int


def human_reference(skeleton_ns: np.ndarray, skeleton_m: np.ndarray, fsr_ns: np.ndarray, fsr_counts: np.ndarray,
                    spec: HandSpec, retarget_config: RetargetConfig, calibration: FsrCalibration, *,
                    control_rate_hz: float = 100.0, glove_config: GloveSkeletonConfig | None = None,
                    teleop_config: TeleopReferenceConfig | None = None) -> HumanReference:
    """(q*, F*) at the control rate from skeletons [N, 25, 3] m at ``skeleton_ns`` and FSR counts [M, F] at
    ``fsr_ns`` (see the module docstring). Raises ValueError when no tick has both inputs."""
    calibration.check_fingers(spec.finger_names)
    glove_config = glove_config or GloveSkeletonConfig()
    retargeter = retarget_config.build(spec)
    reference = TeleopReference(retargeter.retarget, spec, teleop_config or TeleopReferenceConfig())
    skeleton_ns = np.asarray(skeleton_ns, dtype=np.int64)
    fsr_ns = np.asarray(fsr_ns, dtype=np.int64)
    forces = calibration.counts_to_newtons(np.asarray(fsr_counts, dtype=np.float64))
    if skeleton_ns.size == 0 or fsr_ns.size == 0:
        raise ValueError("a human demonstration needs glove skeletons and FSR samples")
    origin = int(min(skeleton_ns[0], fsr_ns[0]))
    start = int(max(skeleton_ns[0], fsr_ns[0]))
    clock = control_clock(start, int(max(skeleton_ns[-1], fsr_ns[-1])), control_rate_hz)
    # Events in time order; at equal times the skeleton goes first (index 0 before 1).
    times = np.concatenate([skeleton_ns, fsr_ns])
    kinds = np.concatenate([np.zeros(skeleton_ns.size, dtype=np.int8), np.ones(fsr_ns.size, dtype=np.int8)])
    indices = np.concatenate([np.arange(skeleton_ns.size), np.arange(fsr_ns.size)])
    order = np.lexsort((kinds, times))
    q_rows, f_rows, ticks = [], [], []
    dropped = held = 0
    event = 0
    for tick_ns in clock.tolist():
        while event < order.size and times[order[event]] <= tick_ns:
            k = order[event]
            at_s = (int(times[k]) - origin) / NS_PER_S
            if kinds[k] == 0:
                try:
                    sample = glove_sample_to_hand(skeleton_m[indices[k]], IDENTITY_QUATERNION_XYZW, glove_config)
                    reference.add_keypoints(sample.keypoints, at_s)
                except (GloveSkeletonError, ValueError):
                    dropped += 1
            else:
                reference.add_force(forces[indices[k]], at_s)
            event += 1
        result = reference.tick((tick_ns - origin) / NS_PER_S)
        if result.q_ref is None:
            continue
        held += int(result.holding)
        ticks.append(tick_ns)
        q_rows.append(spec.clip(result.q_ref))
        f_rows.append(result.force_ref)
    if not ticks:
        raise ValueError("no control tick has both a retargeted glove frame and an FSR force")
    return HumanReference(np.asarray(ticks, dtype=np.int64), np.stack(q_rows), np.stack(f_rows), dropped, held)
