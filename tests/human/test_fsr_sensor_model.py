"""The synthetic FSR: monotone, hysteretic, quantised, noisy, saturating, seeded."""
from __future__ import annotations

import numpy as np
import pytest

from reforce_core.human.fsr_sensor_model import (
    ADC_MAX_COUNTS,
    FsrSensorConfig,
    FsrSensorModel,
    calibration_load_schedule,
    calibration_pairs,
)


def test_counts_rise_with_force_and_stay_zero_below_activation():
    model = FsrSensorModel(5, FsrSensorConfig(noise_counts=0.0), seed=3)
    forces = np.repeat(np.linspace(0.0, 5.0, 200)[:, None], 5, axis=1)
    counts = model.counts(forces)
    assert counts.dtype == np.int32 and counts.shape == (200, 5)
    assert np.all(np.diff(counts, axis=0) >= 0)               # loading: monotone in force
    below = forces[:, 0] < 0.9 * model.config.activation_n
    assert np.all(counts[below] == 0)
    assert np.all(counts[-1] > 2000)
    # The divider compresses: equal force steps give smaller count steps at high force.
    assert np.all(counts[100] - counts[50] > counts[199] - counts[149])


def test_sensors_differ_so_calibration_must_be_per_finger():
    model = FsrSensorModel(5, FsrSensorConfig(noise_counts=0.0), seed=0)
    counts = model.counts(np.full((1, 5), 1.0))[0]
    assert len(set(counts.tolist())) == 5


def test_unloading_reads_higher_than_loading_at_the_same_force():
    model = FsrSensorModel(1, FsrSensorConfig(noise_counts=0.0, hysteresis_fraction=0.2))
    up = np.linspace(0.0, 3.0, 61)
    forces = np.concatenate([up, up[::-1]])[:, None]
    counts = model.counts(forces)[:, 0]
    loading, unloading = counts[:61], counts[61:][::-1]
    mid = slice(10, 50)
    assert np.all(unloading[mid] > loading[mid])
    assert unloading[0] == loading[0] == 0                    # the branches meet at rest


def test_saturates_at_full_scale_and_never_goes_negative():
    model = FsrSensorModel(2, FsrSensorConfig(noise_counts=30.0), seed=1)
    counts = model.counts(np.array([[1e4, 0.0]] * 50))
    assert counts[:, 0].max() == ADC_MAX_COUNTS and counts.max() <= ADC_MAX_COUNTS
    assert counts[:, 1].min() == 0


def test_noise_is_seeded_and_has_the_configured_size():
    forces = np.full((2000, 1), 1.5)
    a = FsrSensorModel(1, seed=7).counts(forces)
    b = FsrSensorModel(1, seed=7).counts(forces)
    c = FsrSensorModel(1, seed=8).counts(forces)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    std = float(np.std(a))
    assert 0.7 * 3.0 < std < 1.3 * 3.0


def test_calibration_pairs_cover_both_branches():
    model = FsrSensorModel(5, seed=2)
    loads = calibration_load_schedule(max_load_n=4.0, n_levels=9, samples_per_level=5)
    counts, got = calibration_pairs(model, loads)
    assert counts.shape == (loads.size, 5) and np.array_equal(got, loads)
    assert loads.max() == 4.0 and loads[0] == loads[-1] == 0.0
    assert np.argmax(loads) < loads.size - 1                    # up, then down


@pytest.mark.parametrize("bad", [dict(sensitivity_s_per_n=0.0), dict(hysteresis_fraction=1.0),
                                 dict(noise_counts=-1.0), dict(activation_n=float("nan")),
                                 dict(adc_max_counts=0)])
def test_config_refuses_nonsense(bad):
    with pytest.raises(ValueError):
        FsrSensorConfig(**bad)


def test_bad_forces_are_refused_with_a_clear_error():
    model = FsrSensorModel(5)
    with pytest.raises(ValueError, match="shape"):
        model.counts(np.zeros((10, 4)))
    with pytest.raises(ValueError, match="NaN"):
        model.counts(np.full((3, 5), np.nan))
