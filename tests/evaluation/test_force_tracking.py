"""Scoring a live run's forces against the demonstration's: zero-order-hold alignment, E_F, ratios, the plot."""
from __future__ import annotations

import numpy as np
import pytest

from reforce_core.evaluation.force_tracking import aligned_force, error_ratios, plot_force_tracking, score_recording


def test_alignment_holds_the_latest_message_at_each_frame():
    # Messages at 10.00, 10.02, 10.05 s; frames every 0.01 s from 10.00 s (reference start).
    t = np.array([10.00, 10.02, 10.05])
    force = np.array([[1.0, 10.0], [2.0, 20.0], [3.0, 30.0]])
    got = aligned_force(t, force, start_s=10.0, n_frames=7, rate_hz=100.0)
    np.testing.assert_array_equal(got[:, 0], [1, 1, 2, 2, 2, 3, 3])
    np.testing.assert_array_equal(got[:, 1], [10, 10, 20, 20, 20, 30, 30])


def test_frames_before_the_first_message_take_the_first_one():
    got = aligned_force(np.array([1.0, 2.0]), np.array([[5.0], [6.0]]), start_s=0.0, n_frames=3, rate_hz=1.0)
    np.testing.assert_array_equal(got[:, 0], [5, 5, 6])


def test_alignment_refuses_an_empty_or_inconsistent_recording():
    with pytest.raises(ValueError, match="no force message"):
        aligned_force(np.zeros(0), np.zeros((0, 2)), 0.0, 3, 100.0)
    with pytest.raises(ValueError, match="3 force times but 2 force rows"):
        aligned_force(np.zeros(3), np.zeros((2, 2)), 0.0, 3, 100.0)


def test_score_is_the_mean_absolute_error_of_the_aligned_force():
    recording = {"force_t_s": np.array([0.5, 0.6]), "force_n": np.array([[1.0, 0.0], [2.0, 4.0]]),
                 "reference_start_s": np.array(0.5)}
    reference = np.array([[1.5, 1.0], [1.0, 1.0]])      # frames at 0.5 s and 0.6 s (10 Hz)
    score = score_recording(recording, reference, rate_hz=10.0)
    # |1-1.5| + |0-1| + |2-1| + |4-1| = 0.5 + 1 + 1 + 3 = 5.5 over 4 values; per finger (0.5+1)/2, (1+3)/2.
    assert score["e_f_n"] == pytest.approx(1.375)
    assert score["per_finger_e_f_n"] == pytest.approx([0.75, 2.0])
    np.testing.assert_array_equal(score["measured"], [[1.0, 0.0], [2.0, 4.0]])


def test_ratios_put_the_subject_over_every_other_controller():
    assert error_ratios({"reforce": 0.1, "replay": 0.4, "admittance": 0.2}) == \
        pytest.approx({"reforce/replay": 0.25, "reforce/admittance": 0.5})
    assert error_ratios({"reforce": 0.1, "replay": 0.0}) == {}
    assert error_ratios({"replay": 0.4}) == {}


def test_the_plot_is_written(tmp_path):
    reference = np.zeros((20, 2))
    path = plot_force_tracking(tmp_path / "f.png", reference, 100.0, {"replay": reference + 0.1},
                               {"replay": 0.1}, ("thumb", "index"))
    assert path.stat().st_size > 1000
