"""QoS profiles of the ReForce wire contract, each with the reason for its choice.

Compatibility rule (DDS request/offer): a best-effort subscription receives
from a reliable publisher; a reliable subscription receives nothing from a
best-effort publisher (the middleware reports "incompatible QoS" and never
matches them). So the weaker side belongs on the subscription wherever a
foreign node might sit at the other end.

Every function returns a fresh ``QoSProfile``, so a caller may adjust its copy.
Liveliness is set (automatic) rather than left to the system default, so
``rclpy.qos.qos_check_compatible`` gives a definite answer.
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

SENSOR_DEPTH = 5
"""History depth of sensor streams, messages (as ``qos_profile_sensor_data``)."""
RECORDING_DEPTH = 1000
"""History depth of recording subscriptions, messages (10 s of a 100 Hz stream)."""


def _volatile_keep_last(depth: int, reliability: ReliabilityPolicy) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=reliability,
        durability=DurabilityPolicy.VOLATILE,
        liveliness=LivelinessPolicy.AUTOMATIC,
    )


def sensor_qos() -> QoSProfile:
    """Sensor and reference streams: best effort, keep last 5, volatile.

    For /xhand/joint_states, /xhand/fingertip_force, /human/fingertip_force,
    /reforce/reference/* (q*, F*) and /human/hand_keypoints, published and
    subscribed with this profile. Each sample supersedes the previous one, so
    a lost sample must not be retransmitted late, and a late joiner wants the
    next sample, not history. Same history, depth, reliability and durability
    as ``rclpy.qos.qos_profile_sensor_data``.
    A reliable subscriber (e.g. a default-QoS tool) gets nothing from these
    publishers; subscribe with this profile.
    """
    return _volatile_keep_last(SENSOR_DEPTH, ReliabilityPolicy.BEST_EFFORT)


def command_publisher_qos() -> QoSProfile:
    """Command publishers (/xhand/joint_command, /xarm/wrist_target): reliable, keep last 1, volatile.

    A command is an absolute target (q_cmd, rad; a wrist pose) sent at about
    100 Hz; the newest one is the only one that matters. Keep-last 1 means the
    writer never holds an older command to resend once a newer one exists.
    Reliable is chosen for compatibility, not for delivery: a reliable
    publisher is matched by best-effort *and* reliable subscribers, so a
    vendor driver or a default-QoS tool on the other end still receives
    commands, instead of silently receiving nothing.
    """
    return _volatile_keep_last(1, ReliabilityPolicy.RELIABLE)


def command_subscription_qos() -> QoSProfile:
    """Command subscribers (drivers of the hand and arm): best effort, keep last 1, volatile.

    At 100 Hz a late command is worse than a dropped one: the next command
    comes 10 ms later and supersedes it. A best-effort reader never waits for
    a retransmission (no head-of-line blocking behind a lost sample) and depth
    1 never queues a stale command behind a fresh one. It matches publishers
    of either reliability.
    """
    return _volatile_keep_last(1, ReliabilityPolicy.BEST_EFFORT)


def clock_publisher_qos() -> QoSProfile:
    """/clock publisher (simulation driver): reliable, keep last 1, volatile.

    rclpy's own time source subscribes to /clock best effort with depth 1;
    a reliable keep-last-1 publisher serves it and any reliable subscriber too,
    and only the newest time matters.
    """
    return _volatile_keep_last(1, ReliabilityPolicy.RELIABLE)


def recording_qos() -> QoSProfile:
    """Recorders and monitors (test probes, loggers): best effort, keep last 1000, volatile.

    Best effort matches every publisher of the contract, reliable or not. The
    deep history is the difference from the control-loop subscriptions: a
    recorder must keep every sample that arrives even when it falls behind,
    where a controller wants only the newest (``command_subscription_qos``
    keeps 1, so a reader that is late by one period loses a command).
    """
    return _volatile_keep_last(RECORDING_DEPTH, ReliabilityPolicy.BEST_EFFORT)
