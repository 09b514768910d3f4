"""Evaluation figures (matplotlib, Agg backend; no display needed).

- ``plot_force_curves``: per fingertip, the reference force and each
  controller's measured force on one episode (same scenario for all).
- ``plot_summary``: every headline metric per controller with 95 % intervals
  of the mean over episodes.
- ``plot_onset``: force vs time around first contact, averaged over episodes.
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


SUMMARY_PANELS = (   # (summary key, interval key, title, unit, is a rate of episodes)
    ("e_f_n", "e_f_n", "E_F (lower is better)", "N", False),
    ("force_safe_success_rate", "force_safe_success_rate", "force-safe success", "rate", True),
    ("over_force_rate", "over_force_rate", "over-force (lower is better)", "rate", True),
    ("severe_missing_contact_rate", "severe_missing_contact_rate", "severe missing contact (lower)", "rate", True),
    ("held_rate", "held_rate", "object held through the hold", "rate", True),
    ("mean_active_fingers", "mean_active_fingers", "active fingers (ever touched)", "fingers", False),
    ("mean_active_fingers_time_avg", "mean_active_fingers_time_avg", "active fingers (time average)", "fingers",
     False),
)


def _summary_value(summary: dict, key: str) -> float:
    if key in summary:
        return float(summary[key])
    counts = {"over_force_rate": "over_force", "severe_missing_contact_rate": "severe_missing_contact",
              "held_rate": "held"}
    return summary[counts[key]] / summary["completed"] if summary.get("completed") else float("nan")


def plot_summary(results: dict, path: str | Path) -> Path:
    """One panel per metric (E_F, force-safe success, over-force, severe missing contact, held, active
    fingers ever and time-averaged), a bar per controller with its 95 % interval of the mean over
    episodes (``summarize``'s ``ci95``: normal approximation for means, Wilson for rates)."""
    plt = _pyplot()
    summaries = results["controllers"]
    names = list(summaries)
    colors = [f"C{i}" for i in range(len(names))]
    fig, axes = plt.subplots(1, len(SUMMARY_PANELS), figsize=(2.3 * len(SUMMARY_PANELS), 3.4))
    for ax, (key, ci_key, title, unit, is_rate) in zip(axes, SUMMARY_PANELS):
        values = np.array([_summary_value(summaries[n], key) for n in names])
        intervals = [summaries[n].get("ci95", {}).get(ci_key) for n in names]
        low = np.array([v - iv[0] if iv else 0.0 for v, iv in zip(values, intervals)])
        high = np.array([iv[1] - v if iv else 0.0 for v, iv in zip(values, intervals)])
        ax.bar(names, values, yerr=np.vstack([np.clip(low, 0, None), np.clip(high, 0, None)]), capsize=4,
               color=colors)
        if is_rate:
            ax.set_ylim(0, 1)
        ax.set_ylabel(unit)
        ax.set_title(title, fontsize=8)
        ax.tick_params(axis="x", labelrotation=45, labelsize=7)
    cfg = results.get("config", {})
    fig.suptitle(f"suite {cfg.get('suite')}, split {cfg.get('split')}, "
                 f"{len(results.get('dataset', {}).get('evaluated_episodes', []))} episodes; "
                 f"bars: 95 % intervals of the mean over episodes", fontsize=9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_onset(onset: dict, path: str | Path, title: str = "") -> Path:
    """Mean fingertip force (N) vs time (s) from each finger's first reference contact (t = 0): one
    line per controller, the demonstration's force (F_ref) in black and the controllers' reference F*
    dashed; ``onset`` is ``evaluate``'s "onset" summary (``OnsetAccumulator.summary``)."""
    plt = _pyplot()
    time_s = np.asarray(onset["time_s"])
    fig, ax = plt.subplots(figsize=(7, 3.6))
    curves = onset["mean_force_n"]
    for i, name in enumerate(n for n in curves if n not in ("reference", "force_star")):
        ax.plot(time_s, curves[name], lw=1.5, color=f"C{i}",
                label=f"{name} (mean peak {onset['mean_peak_n'][name]:.2f} N)")
    if "reference" in curves:
        ax.plot(time_s, curves["reference"], color="black", lw=2.2,
                label=f"F_ref, demonstration (mean peak {onset['mean_peak_n']['reference']:.2f} N)")
    if "force_star" in curves:
        ax.plot(time_s, curves["force_star"], color="gray", lw=1.0, ls="--", label="F*, controllers' reference")
    ax.axvline(0.0, color="gray", lw=0.8, ls=":")
    ax.set_xlabel("time from the demonstration's first contact (s)")
    ax.set_ylabel("fingertip force (N)")
    windows = onset["windows"].get("reference", 0)
    ax.set_title(title or f"contact onset, mean over {windows} finger contacts", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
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
