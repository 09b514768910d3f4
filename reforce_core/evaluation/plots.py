"""Evaluation figures (matplotlib, Agg backend; no display needed).

- ``plot_force_curves``: per fingertip, the reference force and each
  controller's measured force on one episode (same scenario for all).
- ``plot_summary``: E_F (± sample std over episodes) and force-safe success
  rate per controller.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_force_curves(curves: dict, finger_names, path: str | Path, title: str = "") -> Path:
    """``curves``: controller -> {"force_true" [T,F], "force_metric_ref" [T,F], "force_ref" [T,F], "control_rate_hz"}."""
    plt = _pyplot()
    names = list(curves)
    first = curves[names[0]]
    ref = np.asarray(first["force_metric_ref"])
    target = np.asarray(first["force_ref"])
    dt = 1.0 / float(first["control_rate_hz"])
    fig, axes = plt.subplots(len(finger_names), 1, figsize=(8, 1.8 * len(finger_names)), sharex=True)
    axes = np.atleast_1d(axes)
    for i, (ax, finger) in enumerate(zip(axes, finger_names)):
        t = np.arange(ref.shape[0]) * dt
        ax.plot(t, ref[:, i], color="black", lw=2.0, label="F_ref (demonstration)")
        ax.plot(t, target[:, i], color="gray", lw=1.0, ls="--", label="F* (controller reference)")
        for name in names:
            force = np.asarray(curves[name]["force_true"])
            ax.plot(np.arange(force.shape[0]) * dt, force[:, i], lw=1.2, label=name)
        ax.set_ylabel(f"{finger} (N)")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    axes[0].legend(loc="upper right", fontsize=7, ncol=2)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_summary(results: dict, path: str | Path) -> Path:
    """Bar charts of E_F (N, ± std) and force-safe success rate per controller."""
    plt = _pyplot()
    summaries = results["controllers"]
    names = list(summaries)
    e_f = [summaries[n]["e_f_n"] for n in names]
    std = [0.0 if not np.isfinite(summaries[n]["e_f_std_n"]) else summaries[n]["e_f_std_n"] for n in names]
    success = [summaries[n]["force_safe_success_rate"] for n in names]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(8, 3.2))
    ax1.bar(names, e_f, yerr=std, capsize=4, color="tab:blue")
    ax1.set_ylabel("E_F (N)")
    ax1.set_title("force-tracking error")
    ax2.bar(names, success, color="tab:green")
    ax2.set_ylim(0, 1)
    ax2.set_ylabel("rate")
    ax2.set_title("force-safe success")
    cfg = results.get("config", {})
    fig.suptitle(f"suite {cfg.get('suite')}, split {cfg.get('split')}, "
                 f"{len(results.get('dataset', {}).get('evaluated_episodes', []))} episodes", fontsize=9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def write_eval_plots(results: dict, finger_names, directory: str | Path) -> list[Path]:
    """The summary chart and one force-curve figure per kept episode, into ``directory``."""
    directory = Path(directory)
    paths = [plot_summary(results, directory / "summary.png")]
    for episode, curves in results.get("curves", {}).items():
        any_curve = next(iter(curves.values()))
        paths.append(plot_force_curves(curves, finger_names, directory / f"force_curves_episode_{episode}.png",
                                       title=f"episode {episode} ({any_curve['object_family']}, "
                                             f"{any_curve['perturbation']})"))
    return paths
