"""Contact-onset windows on a hand-made trajectory, with hand-computed values."""
import numpy as np
import pytest

from reforce_core.evaluation.onset import OnsetAccumulator, first_contact_steps, onset_windows


def _hand_made():
    # 10 steps, 3 fingers. Reference: finger 0 touches at step 3 (0.05 is not contact, 0.2 is),
    # finger 1 at step 8 (too late for 2 steps after), finger 2 never.
    ref = np.zeros((10, 3))
    ref[2, 0] = 0.05
    ref[3:, 0] = [0.2, 0.4, 0.6, 0.6, 0.6, 0.6, 0.6]
    ref[8:, 1] = 0.3
    force = np.zeros((10, 3))
    force[:, 0] = [0, 0, 0, 0, 1.5, 0.9, 0.7, 0.6, 0.6, 0.6]   # a spike one step after contact
    force[:, 1] = 0.1
    return force, ref


def test_windows_align_on_the_references_first_contact_of_each_finger():
    force, ref = _hand_made()
    assert first_contact_steps(ref) == [3, 8, None]
    windows, where = onset_windows(force, ref, frames_before=1, frames_after=2)
    # Only finger 0 fits: steps 2..5 of its force; finger 1's window (7..10) runs past the end.
    assert where == [(0, 3)]
    assert windows.tolist() == [[0.0, 0.0, 1.5, 0.9]]
    ref_windows, _ = onset_windows(ref, ref, 1, 2)
    assert ref_windows.tolist() == [[0.05, 0.2, 0.4, 0.6]]
    # A rollout that ended at step 4 keeps no window of finger 0.
    assert onset_windows(force[:4], ref, 1, 2)[0].shape == (0, 4)
    with pytest.raises(ValueError, match="non-negative"):
        onset_windows(force, ref, -1, 2)


def test_accumulated_windows_average_over_episodes_and_chunks():
    force, ref = _hand_made()
    first, second = OnsetAccumulator(1, 2), OnsetAccumulator(1, 2)
    first.add("reforce", onset_windows(force, ref, 1, 2)[0])              # [0, 0, 1.5, 0.9]
    second.add("reforce", onset_windows(force * 0.0 + 0.2, ref, 1, 2)[0])  # [0.2, 0.2, 0.2, 0.2]
    first.merge(second.to_dict())
    summary = first.summary(control_rate_hz=100.0)
    assert summary["mean_force_n"]["reforce"] == pytest.approx([0.1, 0.1, 0.85, 0.55])
    assert summary["mean_peak_n"]["reforce"] == pytest.approx((1.5 + 0.2) / 2)
    assert summary["windows"] == {"reforce": 2}
    assert summary["time_s"] == pytest.approx([-0.01, 0.0, 0.01, 0.02])
