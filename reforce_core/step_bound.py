"""The bound on a joint update per control step (rad), defined once.

The paper bounds the tracker's joint update |Δq| ≤ 0.088 rad per control step (the tanh scale
of its policy); the admittance baseline and the live loop's command-step guard use the same
bound by default, so every controller is held to one limit.
"""
DEFAULT_MAX_STEP_RAD = 0.088
