"""Scoring a live run's fingertip forces against a demonstration's: alignment, E_F, ratios, the plot.

A recording (``reforce_ros.graph_runner --record``, or a test's probe) holds the
measured force messages with their arrival times: ``force_t_s`` [M] s,
``force_n`` [M, F] N, and ``reference_start_s`` (arrival of the first reference
message, i.e. bag time 0, on the same clock). The demonstration's force is
sampled at the control rate: frame k is ``k / rate_hz`` s after bag time 0.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from reforce_core.evaluation.metrics import force_tracking_error, per_finger_error

CONTROLLER_COLOURS = {"reforce": "tab:red", "replay": "tab:blue", "admittance": "tab:green"}
DEFAULT_PLOT_TITLE = "fingertip normal force: reference vs measured, ROS 2 graph on the shipped bag"


def aligned_force(force_t_s: np.ndarray, force_n: np.ndarray, start_s: float, n_frames: int,
                  rate_hz: float) -> np.ndarray:
    """[n_frames, F] N: the latest force message at or before each frame time (zero-order hold).

    Frame k is at ``start_s + k / rate_hz`` s on the messages' clock; a frame before the first
    message takes the first one. Raises ValueError when there is no message.
    """
    force_t_s = np.asarray(force_t_s, dtype=float)
    force_n = np.asarray(force_n, dtype=float)
    if force_t_s.size == 0:
        raise ValueError("the recording holds no force message")
    if force_n.shape[0] != force_t_s.size:
        raise ValueError(f"{force_t_s.size} force times but {force_n.shape[0]} force rows")
    frame_t = float(start_s) + np.arange(int(n_frames)) / float(rate_hz)
    index = np.clip(np.searchsorted(force_t_s, frame_t, side="right") - 1, 0, force_t_s.size - 1)
    return force_n[index]


def score_recording(recording: dict, reference_force_n: np.ndarray, rate_hz: float) -> dict:
    """E_F (N) of a recording against ``reference_force_n`` ([T, F] N at ``rate_hz``), overall and per finger.

    Returns ``{"e_f_n": float, "per_finger_e_f_n": [F] floats, "measured": [T, F] aligned force}``.
    """
    reference = np.asarray(reference_force_n, dtype=float)
    measured = aligned_force(recording["force_t_s"], recording["force_n"], float(recording["reference_start_s"]),
                             reference.shape[0], rate_hz)
    return {"e_f_n": force_tracking_error(measured, reference),
            "per_finger_e_f_n": [float(v) for v in per_finger_error(measured, reference)],
            "measured": measured}


def error_ratios(e_f_n: dict[str, float], subject: str = "reforce") -> dict[str, float]:
    """``{"subject/other": E_F subject / E_F other}`` for every other controller with E_F > 0; {} without ``subject``."""
    if subject not in e_f_n:
        return {}
    return {f"{subject}/{name}": e_f_n[subject] / value for name, value in e_f_n.items()
            if name != subject and value > 0}


def plot_force_tracking(path: Path | str, reference_force_n: np.ndarray, rate_hz: float,
                        measured_n: dict[str, np.ndarray], e_f_n: dict[str, float], finger_names,
                        title: str = DEFAULT_PLOT_TITLE, styles: dict[str, dict] | None = None) -> Path:
    """Per-finger force curves (N over s): the reference and each controller's aligned measured force.

    ``styles``: matplotlib line options per curve name (default: the controller colours)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    reference = np.asarray(reference_force_n, dtype=float)
    times = np.arange(reference.shape[0]) / float(rate_hz)
    figure = Figure(figsize=(10, 2.0 * len(finger_names)))
    FigureCanvasAgg(figure)
    axes = None
    for i, finger in enumerate(finger_names):
        axes = figure.add_subplot(len(finger_names), 1, i + 1)
        axes.plot(times, reference[:, i], color="black", linewidth=2, label="reference (demonstration)")
        for name, force in measured_n.items():
            style = {"color": CONTROLLER_COLOURS.get(name), "linewidth": 1, **(styles or {}).get(name, {})}
            axes.plot(times, force[:, i], label=f"{name} (E_F {e_f_n[name]:.3f} N)", **style)
        axes.set_ylabel(f"{finger} (N)")
        axes.grid(True, alpha=0.3)
        if i == 0:
            axes.legend(loc="upper right", fontsize=7)
    if axes is not None:
        axes.set_xlabel("time since the reference started (s)")
    figure.suptitle(title)
    figure.tight_layout()
    path = Path(path)
    figure.savefig(path, dpi=90)
    return path
