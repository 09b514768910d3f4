"""over_force_events: a made-up trial's over-force events, checked by hand."""
import numpy as np

from reforce_core.evaluation.over_force import over_force_events, summarize_events, trial_phase


def test_events_say_which_finger_when_and_whether_a_reading_could_have_warned(hand_spec):
    n = 8
    rows = {"force_true": np.zeros((n, hand_spec.n_fingers)), "force": np.zeros((n, hand_spec.n_fingers)),
            "q_obs": np.zeros((n, hand_spec.n_joints)), "q_cmd": np.zeros((n, hand_spec.n_joints))}
    index = hand_spec.finger_names.index("index")
    middle = hand_spec.finger_names.index("middle")
    rows["force_true"][:, index] = [0, 0, 0, 3.5, 2.0, 0.5, 0, 0]      # an impact: free, then 3.5 N
    rows["force_true"][:, middle] = [0, 0.2, 0.6, 0.9, 1.2, 1.1, 0.8, 0]   # a squeeze crossing 1 N at step 4
    rows["force"][1:] = rows["force_true"][:-1]                          # the sensor reads one step late
    index_flex = hand_spec.finger_flexion_joints(index)
    rows["q_obs"][:, index_flex] = 0.03 * np.arange(n)[:, None]          # closing 0.03 rad per step per joint
    rows["q_cmd"][:, index_flex] = rows["q_obs"][:, index_flex] + 0.1    # leading by 0.1 rad
    events = over_force_events(rows, 1.0, hand_spec, dt_s=0.01, squeeze_end_s=0.035, hold_end_s=0.06)
    by_finger = {e.finger: e for e in events}
    assert set(by_finger) == {"index", "middle"}
    impact, squeeze = by_finger["index"], by_finger["middle"]
    assert (impact.touch_step, impact.crossing_step, impact.first_sample, impact.phase) == (3, 3, True, "squeeze")
    assert impact.measured_at_crossing_n == 0.0 and impact.true_at_crossing_n == 3.5 and impact.rise_n == 3.5
    np.testing.assert_allclose(impact.closing_speed_rad, 0.03 * len(index_flex))
    np.testing.assert_allclose(impact.lead_rad, 0.1)
    assert impact.steps_over == 2
    assert (squeeze.touch_step, squeeze.crossing_step, squeeze.first_sample, squeeze.phase) == (1, 4, False, "hold")
    np.testing.assert_allclose([squeeze.true_before_n, squeeze.measured_at_crossing_n, squeeze.rise_n],
                               [0.9, 0.9, 0.3])
    # The index hit on its first sample; the middle squeezed over the threshold with its command not leading.
    assert (impact.cause, squeeze.cause) == ("first_touch", "not_pressing")
    summary = summarize_events({0: events, 1: []}, 1.0)
    assert summary["over_force_trials"] == 1 and summary["trials_with_a_first_sample_crossing"] == 1
    assert summary["first_sample_events"] == 1 and summary["sensor_under_threshold_at_crossing"] == 2
    assert summary["events_by_phase"] == {"squeeze": 1, "hold": 1, "after_hold": 0}
    assert summary["events_by_cause"] == {"first_touch": 1, "pressing": 0, "not_pressing": 1}
    assert summary["trials_with_only_not_pressing_events"] == 0   # trial 0 has an impact too
    alone = summarize_events({0: [squeeze]}, 1.0)
    assert alone["trials_with_only_not_pressing_events"] == 1
    assert trial_phase(7, 0.01, 0.035, 0.06) == "after_hold"


def test_a_finger_whose_command_leads_its_joints_in_contact_is_pressing(hand_spec):
    n = 5
    rows = {"force_true": np.zeros((n, hand_spec.n_fingers)), "force": np.zeros((n, hand_spec.n_fingers)),
            "q_obs": np.zeros((n, hand_spec.n_joints)), "q_cmd": np.zeros((n, hand_spec.n_joints))}
    ring = hand_spec.finger_names.index("ring")
    rows["force_true"][:, ring] = [0.0, 0.3, 0.7, 1.4, 1.0]
    ring_flex = hand_spec.finger_flexion_joints(ring)
    rows["q_cmd"][:, ring_flex[0]] = 0.02        # 0.02 rad ahead of the joints: the servo presses
    (event,) = over_force_events(rows, 1.0, hand_spec, dt_s=0.01, squeeze_end_s=1.0, hold_end_s=2.0)
    assert (event.finger, event.first_sample, event.cause) == ("ring", False, "pressing")
    assert event.to_dict()["cause"] == "pressing"
    rows["q_cmd"][:, ring_flex[0]] = 0.004       # within PRESSING_MIN_LEAD_RAD: not pressing
    (event,) = over_force_events(rows, 1.0, hand_spec, dt_s=0.01, squeeze_end_s=1.0, hold_end_s=2.0)
    assert event.cause == "not_pressing"
