"""The force error summed by phase of the reference, on hand-made trajectories."""
from __future__ import annotations

import numpy as np
import pytest

from reforce_core.evaluation.error_phases import (
    PHASES,
    PhaseErrorAccumulator,
    format_phase_errors,
    phase_error_sums,
    reference_phases,
)

RATE_HZ = 10.0   # onset and release of 0.2 s are 2 steps


def _names(phase_column):
    return [PHASES[i] for i in phase_column]


def test_each_fingers_steps_are_split_by_its_own_reference():
    # Finger 0 touches (above 0.05 N) at steps 2-5 of 10; finger 1 never does; finger 2 from step 0 to the end.
    force_ref = np.zeros((10, 3))
    force_ref[2:6, 0] = [0.06, 1.0, 1.0, 0.5]
    force_ref[:, 1] = 0.04
    force_ref[:, 2] = 1.0
    phase = reference_phases(force_ref, RATE_HZ)
    assert _names(phase[:, 0]) == ["before"] * 2 + ["onset"] * 2 + ["hold"] * 2 + ["release"] * 2 + ["after"] * 2
    assert _names(phase[:, 1]) == ["no_contact"] * 10
    assert _names(phase[:, 2]) == ["onset"] * 2 + ["hold"] * 8
    # A longer onset swallows the hold; a zero release goes straight to after.
    assert _names(reference_phases(force_ref, RATE_HZ, onset_s=0.5, release_s=0.0)[:, 0]) == (
        ["before"] * 2 + ["onset"] * 4 + ["after"] * 4)
    with pytest.raises(ValueError, match="control_rate_hz"):
        reference_phases(force_ref, 0.0)
    with pytest.raises(ValueError, match=r"\[T, F\]"):
        reference_phases(force_ref[:, 0], RATE_HZ)


def test_sums_by_phase_give_hand_computed_values_and_add_up_to_the_whole_error():
    force_ref = np.zeros((10, 1))
    force_ref[2:6, 0] = [0.06, 1.0, 1.0, 0.5]
    force = np.zeros((10, 1))
    force[:, 0] = [0.0, 0.3, 0.0, 1.5, 0.6, 0.5, 0.2, 0.0, 0.0, 0.1]
    sums = phase_error_sums(force, force_ref, reference_phases(force_ref, RATE_HZ))
    # before: |0.3| over; onset: steps 2, 3: under 0.06, over 0.5; hold: steps 4, 5: under 0.4, 0;
    # release: steps 6, 7: over 0.2; after: step 9: over 0.1.
    expected = {"no_contact": (0.0, 0.0, 0.0, 0), "before": (0.3, 0.3, 0.0, 2), "onset": (0.56, 0.5, 0.06, 2),
                "hold": (0.4, 0.0, 0.4, 2), "release": (0.2, 0.2, 0.0, 2), "after": (0.1, 0.1, 0.0, 2)}
    for phase, (abs_n, over_n, under_n, steps) in expected.items():
        got = sums[phase]
        assert got["abs_n"] == pytest.approx(abs_n) and got["over_n"] == pytest.approx(over_n)
        assert got["under_n"] == pytest.approx(under_n) and got["steps"] == steps
    assert sum(s["abs_n"] for s in sums.values()) == pytest.approx(np.abs(force - force_ref).sum())
    # A rollout that ended early counts the steps it has.
    short = phase_error_sums(force[:4], force_ref, reference_phases(force_ref, RATE_HZ))
    assert short["onset"]["steps"] == 2 and short["hold"]["steps"] == 0


def test_accumulated_sums_merge_across_chunks_and_print_the_difference():
    force_ref = np.ones((6, 2))
    phase = reference_phases(force_ref, RATE_HZ)
    first, second, total = PhaseErrorAccumulator(), PhaseErrorAccumulator(), PhaseErrorAccumulator()
    first.add("admittance", phase_error_sums(np.full((6, 2), 1.5), force_ref, phase))   # 0.5 over everywhere
    second.add("reforce", phase_error_sums(np.full((6, 2), 0.8), force_ref, phase))     # 0.2 under everywhere
    second.add("admittance", phase_error_sums(np.full((6, 2), 1.5), force_ref, phase))
    total.merge(first.to_dict())
    total.merge(second.to_dict())
    sums = total.to_dict()
    assert sums["admittance"]["onset"]["abs_n"] == pytest.approx(2 * 0.5 * 4)   # two chunks, 2 steps x 2 fingers
    assert sums["admittance"]["hold"]["steps"] == 2 * 8
    assert sums["reforce"]["hold"]["under_n"] == pytest.approx(0.2 * 8)
    table = format_phase_errors(sums)
    total_row = next(line for line in table.splitlines() if line.startswith("total"))
    assert total_row.split()[-1] == f"{0.2 * 12 - 2 * 0.5 * 12:.1f}"   # reforce - admittance, N x steps
