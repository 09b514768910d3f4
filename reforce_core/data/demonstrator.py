"""The force-regulated demonstrator: joint commands that close each finger until it feels its planned force.

``ForceRegulatedPlan`` holds what one episode's demonstrator needs (its approach path, force
targets, gains, contact times); ``ForceRegulatedDemonstrator`` turns it into a joint command per
control step from the forces measured at that step. The generator drives the simulation with it,
and DAgger re-creates it to label the tracker's own rollouts. Angles in rad, forces in N, gains in
rad/(N·s).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reforce_core.hand import HandSpec

EARLY_CONTACT_N = 0.2          # measured force that stops a finger's approach before its planned contact time
MAX_REGULATION_STEP_RAD = 0.02  # largest change of a finger's force-regulation coordinate per control step
REGULATION_RANGE_RAD = (-0.4, 0.6)


@dataclass
class ForceRegulatedPlan:
    """What the force-regulated demonstrator needs, per control step t and finger i.

    q_approach [T, J] (rad): the planned open -> contact path (held at the contact pose after it);
    force_target [T, F] (N): the intended fingertip force; retreat [T, F] (rad): how far the finger
    opens after the release; gain [F] (rad/(N·s)): the integral gain of each finger's force law;
    contact_time_s [F]: when each finger switches from its approach to force regulation;
    excess_gain [F] (rad/(N·s)) or None: the gain while the measured force exceeds the target
    (None: ``gain`` both ways; only DAgger experts set it, ``tracker.closed_loop``);
    max_step_rad: the largest change of a finger's regulation coordinate per control step
    (the demonstrator's MAX_REGULATION_STEP_RAD; only DAgger experts change it);
    force_limit_n [F] (N) or None: while a finger's measured force exceeds it, the finger backs
    off at max_step_rad per step whatever its gain (None: no such reflex).
    """

    times: np.ndarray
    q_approach: np.ndarray
    force_target: np.ndarray
    retreat: np.ndarray
    gain: np.ndarray
    contact_time_s: np.ndarray
    excess_gain: np.ndarray | None = None
    max_step_rad: float = MAX_REGULATION_STEP_RAD
    force_limit_n: np.ndarray | None = None


class ForceRegulatedDemonstrator:
    """Turns a ForceRegulatedPlan into joint commands from the measured forces, step by step.

    Each finger follows its approach path until its planned contact time, or stops advancing
    earlier if its measured force exceeds EARLY_CONTACT_N. From then on a scalar coordinate s_i
    along the finger's flexion joints integrates the force error:
    s_i <- s_i + dt * gain_i * (F_target_i - F_measured_i), bounded per step; the command is
    the approach pose + (s_i - retreat_i) along the flexion joints. Above the plan's force limit
    the finger backs off at the full step bound. A finger whose object is
    farther than planned keeps closing until it feels the target force; one that touches early
    stops, so the demonstrations contain force-driven corrections, not only a replayed path.
    """

    def __init__(self, plan: ForceRegulatedPlan, spec: HandSpec, control_dt_s: float):
        self.plan = plan
        self.spec = spec
        self.dt = control_dt_s
        self.regulation = np.zeros(spec.n_fingers)
        self.engaged = np.zeros(spec.n_fingers, dtype=bool)
        self.frozen_pose = plan.q_approach[0].copy()
        self._joint_finger = spec.joint_finger
        self._flexion = spec.flexion_mask.astype(float)

    def command(self, t: int, measured_force: np.ndarray) -> np.ndarray:
        """Joint command (rad) for control step ``t`` given this step's measured forces (N)."""
        plan = self.plan
        self.engaged |= (plan.times[t] >= plan.contact_time_s) | (measured_force > EARLY_CONTACT_N)
        approaching = ~self.engaged[self._joint_finger]
        self.frozen_pose[approaching] = plan.q_approach[t, approaching]
        error = plan.force_target[t] - measured_force
        gain = plan.gain if plan.excess_gain is None else np.where(error < 0, plan.excess_gain, plan.gain)
        step = np.clip(self.dt * gain * error, -plan.max_step_rad, plan.max_step_rad)
        if plan.force_limit_n is not None:
            step = np.where(measured_force > plan.force_limit_n, -plan.max_step_rad, step)
        regulated = np.clip(self.regulation + step, *REGULATION_RANGE_RAD)
        self.regulation = np.where(self.engaged, regulated, self.regulation)
        offset = (self.regulation - plan.retreat[t])[self._joint_finger]
        return self.spec.clip(self.frozen_pose + offset * self._flexion)
