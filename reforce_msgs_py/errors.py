"""The two exception types of the wire contract.

``MessageRejected`` says why one message was refused, with a ``reason`` from
``REJECT_REASONS`` so that a node can count drops by reason (see
``reforce_msgs_py.drops.DropCounter``). ``BagError`` says why a bag could not
be read or written. Both are ``ValueError``s.
"""
from __future__ import annotations

NON_FINITE = "non_finite"
"""A value is NaN or infinite."""
WRONG_SIZE = "wrong_size"
"""An array has a different length or shape than the HandSpec requires."""
UNKNOWN_JOINT = "unknown_joint"
"""A JointState names a joint that this hand does not have."""
MISSING_JOINT = "missing_joint"
"""A JointState lacks a joint that this hand has."""
DUPLICATE_JOINT = "duplicate_joint"
"""A JointState names the same joint twice."""
BAD_LAYOUT = "bad_layout"
"""A MultiArray layout is not the one the contract names (label, stride, offset, dims)."""
MISMATCHED_LENGTHS = "mismatched_lengths"
"""JointState name/position/velocity/effort arrays disagree in length."""

OUT_OF_RANGE = "out_of_range"
"""A value lies outside the range its field allows (e.g. FSR counts beyond the 12-bit ADC)."""
BAD_QUATERNION = "bad_quaternion"
"""An orientation is not a unit quaternion."""
WRONG_FRAME = "wrong_frame"
"""A stamped message names another ``header.frame_id`` than the contract's."""

REJECT_REASONS = frozenset({
    NON_FINITE, WRONG_SIZE, UNKNOWN_JOINT, MISSING_JOINT, DUPLICATE_JOINT, BAD_LAYOUT, MISMATCHED_LENGTHS,
    OUT_OF_RANGE, BAD_QUATERNION, WRONG_FRAME,
})
"""Every value ``MessageRejected.reason`` can take."""


class MessageRejected(ValueError):
    """A message (incoming or about to be sent) breaks the wire contract.

    ``reason`` is one of ``REJECT_REASONS``; ``detail`` is a human-readable
    explanation naming the offending joints, sizes or labels.
    """

    def __init__(self, reason: str, detail: str):
        if reason not in REJECT_REASONS:
            raise ValueError(f"unknown rejection reason {reason!r}; known: {', '.join(sorted(REJECT_REASONS))}")
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


class BagError(ValueError):
    """A bag is missing, corrupt, lacks a topic or holds messages that break the contract.

    ``reason`` is the ``MessageRejected.reason`` when a message inside the bag
    was refused, else ``None``.
    """

    def __init__(self, message: str, reason: str | None = None):
        super().__init__(message)
        self.reason = reason
