"""The parameters that put a graph in lockstep, defined once (no rclpy import: the CLIs that spawn graphs use it).

In lockstep sim_driver_node steps only once the command answering its last measurement has arrived, and the
controller node steps once per driver sample (``tick_on_force``) and redoes a step for a reference that came
after it (``revise_on_reference``), so a run over DDS has the offline rollout's timing. Where the reference
comes from a player on the driver's clock (reference_player_node, act_node), each sample also waits for the
reference of its own instant (``reference_wait_s``): a revision would otherwise race the driver's next step on
a loaded machine. retarget_node stamps q* with the glove's sample time, so the teleoperation graph does not wait.
"""
from __future__ import annotations

LOCKSTEP_PARAMETERS = ("lockstep:=true", "tick_on_force:=true", "revise_on_reference:=true")
"""``name:=value`` parameters every node of a lockstep graph gets (the driver and the controller declare them)."""

LOCKSTEP_REFERENCE_WAIT_S = 0.1
"""``reference_wait_s`` (wall-clock s) with a player on the driver's clock: long enough for a loaded machine's
player, short enough that the samples after the reference's end cost little."""

PLAYER_LOCKSTEP_PARAMETERS = LOCKSTEP_PARAMETERS + (f"reference_wait_s:={LOCKSTEP_REFERENCE_WAIT_S}",)
"""LOCKSTEP_PARAMETERS for a graph whose reference comes from a player on the driver's clock."""


def parameter_args(parameters: tuple[str, ...]) -> tuple[str, ...]:
    """``name:=value`` parameters as the ``-p name:=value ...`` arguments after ``--ros-args``."""
    return tuple(arg for parameter in parameters for arg in ("-p", parameter))
