"""FSR calibration: the fit recovers a known nonlinear curve from noisy hysteretic pairs; YAML, tare, saturation."""
import numpy as np
import pytest
from human_helpers import hysteretic_pairs, true_newtons

from reforce_core.human.fsr_calibration import (
    FsrCalibration,
    FsrCurve,
    FsrPairs,
    fit_fsr_calibration,
    fit_pairs,
    infer_loading,
    read_pairs_csv,
    write_pairs_csv,
)

RECOVERY_TOLERANCE = 0.02
"""Largest error of the fitted curve against the true one over the loaded range, as a fraction of full load."""


@pytest.mark.parametrize("gain_n, exponent", [(8.0, 1.0), (5.0, 1.3), (12.0, 0.8)])
def test_the_fit_recovers_a_known_curve_from_noisy_hysteretic_pairs(gain_n, exponent):
    rng = np.random.default_rng(11)
    max_load = 20.0
    counts, loads, loading = hysteretic_pairs(rng, gain_n, exponent, max_load, hysteresis=0.06)
    fit = fit_fsr_calibration(counts, loads, loading)
    lo, hi = np.interp([0.5, max_load], true_newtons(np.arange(4000), gain_n, exponent), np.arange(4000))
    grid = np.linspace(lo, hi, 200)
    error = np.abs(fit.curve.newtons(grid) - true_newtons(grid, gain_n, exponent))
    assert error.max() < RECOVERY_TOLERANCE * max_load, error.max()
    assert fit.curve.exponent == pytest.approx(exponent, rel=0.1)
    # a straight line through the same rows is far worse: the nonlinearity matters
    line = np.polyfit(counts, loads, 1)
    assert np.abs(np.polyval(line, grid) - true_newtons(grid, gain_n, exponent)).max() > 3 * error.max()
    # hysteresis: the branches differ by about 2 * 6 % of the load at the top of the range
    true_gap = 2 * 0.06 * max_load
    assert fit.hysteresis_max_n == pytest.approx(true_gap, rel=0.35)
    assert 0 < fit.hysteresis_mean_n < fit.hysteresis_max_n
    # the two branches straddle the calibration curve
    mid = np.linspace(lo, hi, 50)[10:-5]
    assert np.all(fit.loading_curve.newtons(mid) > fit.curve.newtons(mid))
    assert np.all(fit.unloading_curve.newtons(mid) < fit.curve.newtons(mid))


def test_the_calibration_is_monotone_and_clamps_at_saturation():
    rng = np.random.default_rng(2)
    counts, loads, loading = hysteretic_pairs(rng)
    curve = fit_fsr_calibration(counts, loads, loading, saturation_counts=3900).curve
    forces = curve.newtons(np.arange(0, 4096))
    assert np.all(np.diff(forces[:3900]) > 0) and np.all(np.isfinite(forces))
    assert forces[-1] == forces[3900] == curve.newtons(3900)


def test_loading_is_inferred_from_the_load_sequence():
    assert infer_loading([0, 1, 2, 2, 1, 0, 0, 1]).tolist() == [True, True, True, True, False, False, False, True]
    rng = np.random.default_rng(4)
    counts, loads, loading = hysteretic_pairs(rng)
    loaded = loads > 0  # at zero load the direction is a tie
    assert np.array_equal(infer_loading(loads)[loaded], loading[loaded])
    explicit, inferred = fit_fsr_calibration(counts, loads, loading), fit_fsr_calibration(counts, loads)
    assert inferred.hysteresis_max_n == pytest.approx(explicit.hysteresis_max_n, rel=0.05)


def test_bad_pairs_are_refused_with_a_reason():
    with pytest.raises(ValueError, match="at least 4"):
        fit_fsr_calibration([1, 2, 3], [0.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="finite"):
        fit_fsr_calibration([1, 2, 3, np.nan], [0.0, 1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=">= 0 N"):
        fit_fsr_calibration([1, 2, 3, 4], [0.0, -1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="increasing"):
        fit_fsr_calibration([100, 200, 300, 400, 500], [5.0, 4.0, 3.0, 2.0, 1.0])
    with pytest.raises(ValueError, match="same counts"):
        fit_fsr_calibration([7, 7, 7, 7], [0.0, 1.0, 2.0, 3.0])


def _calibration(names=("a", "b")) -> FsrCalibration:
    curves = tuple(FsrCurve(gain_n=8.0 + i, exponent=1.1, offset_n=-0.1, saturation_counts=4000)
                   for i in range(len(names)))
    return FsrCalibration(finger_names=names, curves=curves, fit_report={names[0]: {"rms_residual_n": 0.1}})


def test_yaml_round_trip_and_finger_check(tmp_path):
    calibration = _calibration()
    loaded = FsrCalibration.from_yaml(calibration.to_yaml(tmp_path / "calib.yaml"))
    assert loaded == calibration and loaded.fit_report == {"a": {"rms_residual_n": 0.1}}
    counts = np.array([[0, 100], [2000, 3999], [4095, 10]])
    np.testing.assert_allclose(loaded.counts_to_newtons(counts), calibration.counts_to_newtons(counts))
    loaded.check_fingers(("a", "b"))
    with pytest.raises(ValueError, match="fingers"):
        loaded.check_fingers(("a", "b", "c"))
    (tmp_path / "bad.yaml").write_text("fsr_calibration: {finger_names: [a], fingers: {}}\n")
    with pytest.raises(ValueError, match="without a curve: a"):
        FsrCalibration.from_yaml(tmp_path / "bad.yaml")
    (tmp_path / "neg.yaml").write_text("fsr_calibration: {finger_names: [a], fingers: {a: {gain_n: -1, exponent: 1}}}\n")
    with pytest.raises(ValueError, match="gain_n must be > 0"):
        FsrCalibration.from_yaml(tmp_path / "neg.yaml")
    with pytest.raises(FileNotFoundError):
        FsrCalibration.from_yaml(tmp_path / "missing.yaml")


def test_tare_and_saturation_flags():
    calibration = _calibration()
    rest = np.array([[300, 200], [310, 190], [290, 210]])
    tared = calibration.tared(rest)
    np.testing.assert_allclose(tared.counts_to_newtons(rest).mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(tared.counts_to_newtons([2000, 2000]),
                               calibration.counts_to_newtons([2000, 2000]) - np.array(tared.tare_n))
    assert calibration.saturated([3999, 4000]).tolist() == [False, True]
    assert calibration.saturated([[4095, 0]]).tolist() == [[True, False]]
    with pytest.raises(ValueError, match="2 fingers"):
        calibration.counts_to_newtons([1, 2, 3])


def test_pairs_csv_round_trip_and_errors(tmp_path):
    rng = np.random.default_rng(5)
    pairs = {}
    for name in ("thumb", "index"):
        counts, loads, loading = hysteretic_pairs(rng)
        pairs[name] = FsrPairs(counts, loads, loading)
    path = write_pairs_csv(tmp_path / "pairs.csv", pairs)
    read = read_pairs_csv(path)
    assert list(read) == ["thumb", "index"]
    np.testing.assert_allclose(read["index"].counts, pairs["index"].counts)
    np.testing.assert_allclose(read["index"].loads_n, pairs["index"].loads_n, rtol=1e-5)
    assert np.array_equal(read["thumb"].loading, pairs["thumb"].loading)
    calibration, fits = fit_pairs(read, ("thumb", "index"))
    assert calibration.finger_names == ("thumb", "index") and len(fits) == 2
    with pytest.raises(ValueError, match="missing \\['middle'\\]"):
        fit_pairs(read, ("thumb", "index", "middle"))
    (tmp_path / "bad.csv").write_text("finger,counts,load_n\nthumb,12,oops\n")
    with pytest.raises(ValueError, match="bad.csv:2"):
        read_pairs_csv(tmp_path / "bad.csv")
    (tmp_path / "header.csv").write_text("finger,adc\nthumb,12\n")
    with pytest.raises(ValueError, match="header"):
        read_pairs_csv(tmp_path / "header.csv")


def test_calibrate_fsr_cli_writes_yaml_and_png(tmp_path, capsys):
    from reforce_core.cli import main
    from reforce_core.hand import load_hand_spec

    spec = load_hand_spec()
    rng = np.random.default_rng(8)
    pairs = {}
    for i, name in enumerate(spec.finger_names):
        counts, loads, loading = hysteretic_pairs(rng, gain_n=6.0 + i, exponent=1.1)
        pairs[name] = FsrPairs(counts, loads, None)  # no direction column: inferred from the load sequence
    csv_path = write_pairs_csv(tmp_path / "pairs.csv", pairs)
    yaml_path, png_path = tmp_path / "calib.yaml", tmp_path / "fit.png"
    assert main(["calibrate-fsr", "--pairs", str(csv_path), "--out", str(yaml_path), "--png", str(png_path)]) == 0
    printed = capsys.readouterr().out
    assert "hysteresis max" in printed and "residual rms" in printed
    calibration = FsrCalibration.from_yaml(yaml_path)
    calibration.check_fingers(spec.finger_names)
    assert calibration.fit_report[spec.finger_names[0]]["hysteresis_max_n"] > 0
    assert png_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # a pairs file for another hand is one clear error, exit status 2
    del pairs[spec.finger_names[-1]]
    write_pairs_csv(tmp_path / "four.csv", pairs)
    assert main(["calibrate-fsr", "--pairs", str(tmp_path / "four.csv"), "--out", str(tmp_path / "x.yaml")]) == 2
    assert f"missing ['{spec.finger_names[-1]}']" in capsys.readouterr().err


def test_the_stream_decodes_calibrates_and_tares():
    from reforce_core.human.fsr_protocol import FsrProtocolError, format_fsr_line
    from reforce_core.human.fsr_stream import FsrReading, FsrStream

    calibration = _calibration()
    stream = FsrStream(2, calibration, tare_window=3)
    with pytest.raises(ValueError, match="3 recent samples"):
        stream.tare()
    lines = b"".join(format_fsr_line(s, [300 + s, 200]) for s in range(3)) + b"junk\n" + format_fsr_line(5, [4095, 0])
    out = stream.feed(lines)
    assert [type(item) for item in out] == [FsrReading] * 3 + [FsrProtocolError, FsrReading]
    np.testing.assert_allclose(out[0].forces_n, calibration.counts_to_newtons([300, 200]))
    assert out[-1].lost == 2 and out[-1].saturated.tolist() == [True, False]
    with pytest.raises(ValueError, match="saturated"):
        stream.tare()  # the window holds a saturated sample
    stream.feed(b"".join(format_fsr_line(s, [301, 200]) for s in range(6, 9)))
    tare = stream.tare()
    np.testing.assert_allclose(tare, calibration.counts_to_newtons([301, 200]))
    (reading,) = stream.feed(format_fsr_line(9, [301, 200]))
    np.testing.assert_allclose(reading.forces_n, 0.0, atol=1e-12)
    raw = FsrStream(2, None).feed(format_fsr_line(1, [5, 6]))[0]
    assert raw.forces_n is None and raw.counts.tolist() == [5, 6]
    with pytest.raises(ValueError, match="no calibration"):
        FsrStream(2, None, tare_window=1).tare()
