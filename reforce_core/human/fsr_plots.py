"""The FSR calibration figure (matplotlib, Agg backend): per finger, the fit over the rows and its residuals."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from reforce_core.human.fsr_calibration import FsrFit


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_fsr_fits(finger_names: Sequence[str], fits: Sequence[FsrFit], path, title: str = "") -> Path:
    """Top row: loading/unloading rows (N against counts), the fitted curve and each branch's curve.
    Bottom row: residuals (measured - fitted, N) against counts. One column per finger. Returns ``path``."""
    plt = _pyplot()
    n = len(fits)
    fig, axes = plt.subplots(2, n, figsize=(3.2 * n, 5.6), sharex="col", squeeze=False,
                             gridspec_kw={"height_ratios": [2.0, 1.0]})
    for column, (name, fit) in enumerate(zip(finger_names, fits)):
        top, bottom = axes[0, column], axes[1, column]
        up, down = fit.loading, ~fit.loading
        top.scatter(fit.counts[up], fit.loads_n[up], s=8, color="tab:blue", label="loading rows")
        top.scatter(fit.counts[down], fit.loads_n[down], s=8, color="tab:orange", label="unloading rows")
        grid = np.linspace(fit.counts.min(), fit.counts.max(), 300)
        top.plot(grid, fit.curve.newtons(grid), color="black", lw=1.8, label="calibration")
        for curve, color in ((fit.loading_curve, "tab:blue"), (fit.unloading_curve, "tab:orange")):
            if curve is not None:
                top.plot(grid, curve.newtons(grid), color=color, lw=0.9, ls="--")
        width = "n/a" if not np.isfinite(fit.hysteresis_max_n) else f"{fit.hysteresis_max_n:.2f} N"
        top.set_title(f"{name}: exponent {fit.curve.exponent:.2f}\nrms {fit.rms_residual_n:.3f} N, "
                      f"hysteresis {width}", fontsize=9)
        bottom.axhline(0.0, color="black", lw=0.8)
        bottom.scatter(fit.counts[up], fit.residuals_n[up], s=6, color="tab:blue")
        bottom.scatter(fit.counts[down], fit.residuals_n[down], s=6, color="tab:orange")
        bottom.set_xlabel("ADC counts")
        if column == 0:
            top.set_ylabel("known load (N)")
            bottom.set_ylabel("residual (N)")
            top.legend(fontsize=7, loc="upper left")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
