"""Where a trial's over-force comes from: one event per finger whose true force reached the threshold.

For each such finger: when it first touched (true force > ``CONTACT_THRESHOLD_N``) and when its true
force first reached the threshold; whether that was the first sample in contact (the finger was free
one control step before, so no reading of the force could have warned a controller) or after it; the
trial phase; the true and measured (sensor) force at and one step before the crossing; the true
force's rise on that step; the finger's closing speed and its command's lead over the observed
joints one step before (flexion joints). Forces N, angles rad, speeds rad per control step.

Each event also has a cause, what a force cap on the finger's own command could have done about it:

- ``first_touch``: the first sample in contact (the finger was free a step before): an impact no reading warned of;
- ``pressing``: in contact, the finger's command led its joints by more than ``PRESSING_MIN_LEAD_RAD``
  one step before: its own servo pushed it over the threshold;
- ``not_pressing``: in contact, the command did not lead the joints (it held or opened the finger): the force came
  from the object moving onto the finger (a shift, a slip, the lift), faster than any back-off acts.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from reforce_core.evaluation.metrics import CONTACT_THRESHOLD_N
from reforce_core.hand import HandSpec

PRESSING_MIN_LEAD_RAD = 0.005
"""rad: a finger in contact whose flexion command led its joints by more than this was pressed by its servo."""
CAUSES = ("first_touch", "pressing", "not_pressing")


@dataclass(frozen=True)
class OverForceEvent:
    """One finger's first crossing of the threshold (see the module docstring); steps are control steps."""

    finger: str
    touch_step: int
    crossing_step: int
    first_sample: bool
    phase: str
    true_at_crossing_n: float
    measured_at_crossing_n: float
    true_before_n: float
    measured_before_n: float
    rise_n: float
    closing_speed_rad: float
    lead_rad: float
    steps_over: int

    @property
    def cause(self) -> str:
        """``first_touch``, ``pressing`` or ``not_pressing`` (the module docstring)."""
        if self.first_sample:
            return "first_touch"
        return "pressing" if self.lead_rad > PRESSING_MIN_LEAD_RAD else "not_pressing"

    def to_dict(self) -> dict:
        return {**asdict(self), "cause": self.cause}


def trial_phase(step: int, dt_s: float, squeeze_end_s: float, hold_end_s: float) -> str:
    """The phase of a control step: "squeeze" (before the hold starts), "hold" (supports released, the palm
    lifts) or "after_hold"."""
    t = step * dt_s
    return "squeeze" if t < squeeze_end_s else ("hold" if t < hold_end_s else "after_hold")


def over_force_events(rows: dict, threshold_n: float, spec: HandSpec, dt_s: float, squeeze_end_s: float,
                      hold_end_s: float, steps: int | None = None) -> list[OverForceEvent]:
    """The over-force events of one trial's rows (``learned.trial_rows``: force_true, force, q_obs, q_cmd),
    the first ``steps`` of them filled (all by default)."""
    n = len(rows["force_true"]) if steps is None else int(steps)
    force_true, force = rows["force_true"][:n], rows["force"][:n]
    q_obs, q_cmd = rows["q_obs"][:n], rows["q_cmd"][:n]
    flex = spec.flexion_mask
    events = []
    for finger, name in enumerate(spec.finger_names):
        series = force_true[:, finger]
        if not (series >= threshold_n).any():
            continue
        crossing = int(np.argmax(series >= threshold_n))
        touch = int(np.argmax(series > CONTACT_THRESHOLD_N))
        before = max(crossing - 1, 0)
        joints = [j for j in spec.finger_joint_indices[finger] if flex[j]]
        speed = float(np.sum(q_obs[before, joints] - q_obs[max(before - 1, 0), joints]))
        events.append(OverForceEvent(
            finger=name, touch_step=touch, crossing_step=crossing,
            first_sample=bool(crossing == 0 or series[before] <= CONTACT_THRESHOLD_N),
            phase=trial_phase(crossing, dt_s, squeeze_end_s, hold_end_s),
            true_at_crossing_n=float(series[crossing]), measured_at_crossing_n=float(force[crossing, finger]),
            true_before_n=float(series[before]), measured_before_n=float(force[before, finger]),
            rise_n=float(series[crossing] - series[before]), closing_speed_rad=speed,
            lead_rad=float(np.max(q_cmd[before, joints] - q_obs[before, joints])),
            steps_over=int(np.sum(series >= threshold_n))))
    return events


def summarize_events(events_by_trial: dict[int, list[OverForceEvent]], threshold_n: float) -> dict:
    """Counts over trials: over-force trials, those with a first-sample crossing, events by phase and by cause,
    the over-force trials whose every event is ``not_pressing``, and how often the sensor read under the
    threshold when the true force crossed it."""
    events = [e for trial in events_by_trial.values() for e in trial]
    over = [t for t, e in events_by_trial.items() if e]
    return {
        "over_force_trials": len(over),
        "trials_with_a_first_sample_crossing": sum(any(e.first_sample for e in events_by_trial[t]) for t in over),
        "events": len(events),
        "first_sample_events": sum(e.first_sample for e in events),
        "events_by_phase": {p: sum(e.phase == p for e in events) for p in ("squeeze", "hold", "after_hold")},
        "events_by_cause": {c: sum(e.cause == c for e in events) for c in CAUSES},
        "trials_with_only_not_pressing_events": sum(all(e.cause == "not_pressing" for e in events_by_trial[t])
                                                    for t in over),
        "sensor_under_threshold_at_crossing": sum(e.measured_at_crossing_n < threshold_n for e in events),
        "median_rise_n": float(np.median([e.rise_n for e in events])) if events else float("nan"),
        "median_lead_rad": float(np.median([e.lead_rad for e in events])) if events else float("nan"),
    }
