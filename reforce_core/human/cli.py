"""``reforce calibrate-fsr``: fit the FSR counts -> N curves from recorded (finger, counts, load) rows."""
from __future__ import annotations

from pathlib import Path


def _calibrate_fsr(args) -> int:
    import numpy as np

    from reforce_core.hand import load_hand_spec
    from reforce_core.human.fsr_calibration import fit_pairs, read_pairs_csv
    from reforce_core.human.fsr_plots import plot_fsr_fits

    spec = load_hand_spec()
    pairs = read_pairs_csv(Path(args.pairs))
    calibration, fits = fit_pairs(pairs, spec.finger_names, full_scale_counts=args.full_scale_counts,
                                  saturation_counts=args.saturation_counts)
    out = calibration.to_yaml(Path(args.out))
    print(f"wrote {out}")
    for name, fit in zip(spec.finger_names, fits):
        curve = fit.curve
        width = "n/a (needs >= 4 loading and unloading rows)" if not np.isfinite(fit.hysteresis_max_n) else (
            f"max {fit.hysteresis_max_n:.3f} N, mean {fit.hysteresis_mean_n:.3f} N")
        print(f"  {name}: F = {curve.gain_n:.4g} N * x^{curve.exponent:.3f} {curve.offset_n:+.3g} N over "
              f"{fit.counts.size} rows; residual rms {fit.rms_residual_n:.3f} N, max {fit.max_residual_n:.3f} N; "
              f"hysteresis {width}")
    if args.png:
        print(f"wrote {plot_fsr_fits(spec.finger_names, fits, Path(args.png), title=f'FSR calibration: {args.pairs}')}")
    return 0


def register(sub) -> None:
    from reforce_core.human.fsr_calibration import DEFAULT_FULL_SCALE_COUNTS, DEFAULT_SATURATION_COUNTS, MODEL

    p = sub.add_parser(
        "calibrate-fsr", help="fit the FSR counts -> N curves from recorded (counts, known load) rows",
        description=f"Fits, per finger, the divider model {MODEL} (monotone; loading and unloading rows together) "
                    "and reports the residuals and the hysteresis width. PAIRS.csv: header finger,counts,load_n "
                    "and optionally direction (load/unload), one row per reading in recording order; without a "
                    "direction column the direction follows the load sequence.")
    p.add_argument("--pairs", required=True, help="CSV of finger,counts,load_n[,direction] rows")
    p.add_argument("--out", required=True, help="calibration YAML to write (fsr_node's calibration_file)")
    p.add_argument("--png", default=None, help="figure of the fit and its residuals to write (optional)")
    p.add_argument("--full-scale-counts", type=float, default=DEFAULT_FULL_SCALE_COUNTS,
                   help=f"ADC full scale, the divider ratio's pole, counts (default {DEFAULT_FULL_SCALE_COUNTS:g})")
    p.add_argument("--saturation-counts", type=int, default=DEFAULT_SATURATION_COUNTS,
                   help=f"readings at or above are flagged saturated and left out of the fit "
                        f"(default {DEFAULT_SATURATION_COUNTS})")
    p.set_defaults(func=_calibrate_fsr)
