"""Inspect a dataset: counts, force statistics, contact coverage and a plot of a few episodes.

Streams the dataset (one episode in memory at a time, plus the few kept for
the plot). Force percentiles come from a fixed histogram with
``FORCE_BIN_N`` (1 mN) bins over ``FORCE_RANGE_N``, so they are exact to
the bin width; values outside the range land in the edge bins (mean, std
and max are exact). Force and contact statistics cover episodes that did
not fail; failed episodes are counted and listed separately.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from reforce_core.data.episode import PHASES
from reforce_core.data.splits import SPLITS
from reforce_core.data.storage import DatasetError, DatasetReader

CONTACT_THRESHOLD_N = 0.05          # a fingertip is in contact when force_true exceeds this (N)
MANY_MISSING_FINGERS = 3            # "episodes with at least this many fingers never in contact"
FORCE_RANGE_N = (-5.0, 100.0)       # histogram range for percentiles (N)
FORCE_BIN_N = 0.001                 # histogram bin width (N)
FLUSH_VALUES = 2_000_000            # histogram update batch (values), bounds memory
MAX_LISTED_FAILURES = 20


class StreamingForceStats:
    """Per-finger mean, std, p50, p95, max of forces (N) fed an episode at a time."""

    def __init__(self, n_fingers: int):
        self.n_fingers = n_fingers
        self.n_bins = int(round((FORCE_RANGE_N[1] - FORCE_RANGE_N[0]) / FORCE_BIN_N))
        self.counts = np.zeros(n_fingers * self.n_bins, dtype=np.int64)
        self.n = np.zeros(n_fingers, dtype=np.int64)
        self.mean = np.zeros(n_fingers)
        self.m2 = np.zeros(n_fingers)
        self.max = np.full(n_fingers, -np.inf)
        self._pending: list[np.ndarray] = []
        self._pending_values = 0

    def add(self, force: np.ndarray) -> None:
        """Add one episode's forces, ``[T, n_fingers]`` in N."""
        force = np.asarray(force, dtype=np.float64)
        if force.shape[0] == 0:
            return
        n_b = force.shape[0]
        mean_b = force.mean(axis=0)
        m2_b = ((force - mean_b) ** 2).sum(axis=0)
        total = self.n + n_b
        delta = mean_b - self.mean
        self.mean = self.mean + delta * n_b / total
        self.m2 = self.m2 + m2_b + delta**2 * self.n * n_b / total
        self.n = total
        self.max = np.maximum(self.max, force.max(axis=0))
        bins = np.clip(((force - FORCE_RANGE_N[0]) / FORCE_BIN_N).astype(np.int64), 0, self.n_bins - 1)
        self._pending.append((bins + np.arange(self.n_fingers) * self.n_bins).ravel())
        self._pending_values += bins.size
        if self._pending_values >= FLUSH_VALUES:
            self._flush()

    def _flush(self) -> None:
        if self._pending:
            self.counts += np.bincount(np.concatenate(self._pending), minlength=self.counts.size)
            self._pending, self._pending_values = [], 0

    def _percentile(self, finger: int, q: float) -> float:
        counts = self.counts[finger * self.n_bins:(finger + 1) * self.n_bins]
        target = q * self.n[finger]
        bin_index = int(np.searchsorted(np.cumsum(counts), target, side="left"))
        return FORCE_RANGE_N[0] + (min(bin_index, self.n_bins - 1) + 0.5) * FORCE_BIN_N

    def result(self, finger_names) -> dict:
        self._flush()
        out = {}
        for f, name in enumerate(finger_names):
            if self.n[f] == 0:
                out[name] = {k: math.nan for k in ("mean", "std", "p50", "p95", "max")}
                continue
            out[name] = {"mean": float(self.mean[f]), "std": float(math.sqrt(self.m2[f] / self.n[f])),
                         "p50": self._percentile(f, 0.50), "p95": self._percentile(f, 0.95),
                         "max": float(self.max[f])}
        return out


def _pick_for_plot(distinct: list, extra: list, record, n_plot: int) -> None:
    """Keep up to ``n_plot`` non-failed episodes of distinct families, and spares of repeated ones."""
    if record.failed or n_plot <= 0:
        return
    if len(distinct) < n_plot and record.family_index not in {r.family_index for r in distinct}:
        distinct.append(record)
    elif len(extra) < n_plot:
        extra.append(record)


def inspect_dataset(path: Path | str, png_path: Path | str | None = None, n_plot: int = 4,
                    split: str | None = None, print_report: bool = True) -> dict:
    """Statistics of the dataset at ``path`` (forces in N); writes a PNG of ``n_plot`` episodes if asked.

    Returns a dict with ``splits`` (episodes, frames, failed per split),
    ``failed`` (count and the first few episode indices with reasons),
    ``force_true`` and ``force_sensor`` (per finger: mean, std, p50, p95,
    max in N), ``contact_fraction`` (per finger: fraction of frames with
    force_true > 0.05 N), ``missing_contact_fraction`` (fraction of
    (episode, finger) pairs never in contact), ``episodes_many_fingers_missing_fraction``
    (fraction of episodes with >= 3 fingers never in contact) and ``png``.
    """
    reader = DatasetReader(path)
    if len(reader) == 0:
        raise DatasetError(f"{reader.path} holds no complete shard yet")
    spec = reader.hand_spec
    fingers = spec.finger_names
    per_split = {s: {"episodes": 0, "frames": 0, "failed": 0} for s in SPLITS}
    failures: list[dict] = []
    n_failed = 0
    true_stats = StreamingForceStats(spec.n_fingers)
    sensor_stats = StreamingForceStats(spec.n_fingers)
    contact_frames = np.zeros(spec.n_fingers, dtype=np.int64)
    frames_ok = 0
    missing_pairs = 0
    episodes_ok = 0
    episodes_many_missing = 0
    distinct: list = []
    extra: list = []
    for record in reader.iter_episodes(split=split):
        row = per_split[record.split]
        row["episodes"] += 1
        row["frames"] += record.n_steps
        if record.failed:
            row["failed"] += 1
            n_failed += 1
            if len(failures) < MAX_LISTED_FAILURES:
                failures.append({"episode_index": record.episode_index, "reason": record.failure_reason})
            continue
        in_contact = record.force_true > CONTACT_THRESHOLD_N
        contact_frames += in_contact.sum(axis=0)
        frames_ok += record.n_steps
        never = ~in_contact.any(axis=0)
        missing_pairs += int(never.sum())
        episodes_ok += 1
        episodes_many_missing += int(never.sum() >= MANY_MISSING_FINGERS)
        true_stats.add(record.force_true)
        sensor_stats.add(record.force)
        _pick_for_plot(distinct, extra, record, n_plot)

    kept = (distinct + extra)[:max(n_plot, 0)]

    summary = {
        "path": str(reader.path),
        "hand": spec.name,
        "episodes": sum(r["episodes"] for r in per_split.values()),
        "frames": sum(r["frames"] for r in per_split.values()),
        "planned_episodes": reader.total_episodes,
        "splits": per_split,
        "failed": {"count": n_failed, "first": failures},
        "contact_threshold_n": CONTACT_THRESHOLD_N,
        "force_true": true_stats.result(fingers),
        "force_sensor": sensor_stats.result(fingers),
        "contact_fraction": {name: (float(contact_frames[f] / frames_ok) if frames_ok else math.nan)
                             for f, name in enumerate(fingers)},
        "missing_contact_fraction": missing_pairs / (episodes_ok * spec.n_fingers) if episodes_ok else math.nan,
        "episodes_many_fingers_missing_fraction": episodes_many_missing / episodes_ok if episodes_ok else math.nan,
        "many_fingers_missing_threshold": MANY_MISSING_FINGERS,
        "png": None,
    }
    if png_path is not None and kept:
        summary["png"] = str(plot_episodes(kept, fingers, spec.finger_joint_indices, png_path))
    if print_report:
        print(format_report(summary))
    return summary


def format_report(summary: dict) -> str:
    """The summary as a short human-readable text."""
    lines = [f"dataset {summary['path']} (hand {summary['hand']}): {summary['episodes']} episodes "
             f"of {summary['planned_episodes']} planned, {summary['frames']} frames"]
    for name, row in summary["splits"].items():
        lines.append(f"  {name:5s}: {row['episodes']:8d} episodes {row['frames']:10d} frames {row['failed']:6d} failed")
    failed = summary["failed"]
    lines.append(f"failed episodes: {failed['count']}")
    for item in failed["first"]:
        lines.append(f"  episode {item['episode_index']}: {item['reason']}")
    for key, label in (("force_true", "solver force"), ("force_sensor", "sensor force")):
        lines.append(f"{label} per finger (N):   mean     std     p50     p95     max")
        for finger, s in summary[key].items():
            lines.append(f"  {finger:8s}             {s['mean']:7.3f} {s['std']:7.3f} {s['p50']:7.3f} "
                         f"{s['p95']:7.3f} {s['max']:7.3f}")
    threshold = summary["contact_threshold_n"]
    lines.append(f"contact fraction (frames with force_true > {threshold} N): " +
                 ", ".join(f"{f} {v:.3f}" for f, v in summary["contact_fraction"].items()))
    lines.append(f"missing contact: {summary['missing_contact_fraction']:.3f} of (episode, finger) pairs never touch; "
                 f"{summary['episodes_many_fingers_missing_fraction']:.3f} of episodes have "
                 f">= {summary['many_fingers_missing_threshold']} fingers never in contact")
    if summary["png"]:
        lines.append(f"plot: {summary['png']}")
    return "\n".join(lines)


def plot_episodes(records: list, finger_names, finger_joint_indices, png_path: Path | str) -> Path:
    """PNG of per-finger forces (N) and joint angles (rad, q_obs solid, q_cmd dashed) against time (s)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    png_path = Path(png_path)
    png_path.parent.mkdir(parents=True, exist_ok=True)
    colours = plt.get_cmap("tab10")
    fig, axes = plt.subplots(len(records), 2, figsize=(13, 2.8 * len(records)), squeeze=False, sharex="row")
    for row, record in enumerate(records):
        t = np.arange(record.n_steps) / record.control_rate_hz
        ax_force, ax_joint = axes[row]
        for f, name in enumerate(finger_names):
            ax_force.plot(t, record.force_true[:, f], color=colours(f), lw=1.4, label=name)
            ax_force.plot(t, record.force[:, f], color=colours(f), lw=0.6, alpha=0.5)
            for j in finger_joint_indices[f]:
                ax_joint.plot(t, record.q_obs[:, j], color=colours(f), lw=1.2)
                ax_joint.plot(t, record.q_cmd[:, j], color=colours(f), lw=0.9, ls="--")
        changes = np.flatnonzero(np.diff(record.phase.astype(np.int64))) + 1
        for ax in (ax_force, ax_joint):
            for c in changes:
                ax.axvline(t[c], color="0.75", lw=0.6, zorder=0)
        if len(changes):
            for c in changes:
                ax_force.text(t[c], 1.0, PHASES[int(record.phase[c])], rotation=90, fontsize=6, va="top",
                              color="0.4", transform=ax_force.get_xaxis_transform())
        obj = record.params.get("family", {}).get("object", {}).get("family", "") if isinstance(
            record.params.get("family"), dict) else ""
        ax_force.set_title(f"episode {record.episode_index} (family {record.family_index} {obj}, {record.split}): "
                           "fingertip force", fontsize=9)
        ax_joint.set_title(f"episode {record.episode_index}: joint angles", fontsize=9)
        ax_force.set_ylabel("force (N)")
        ax_joint.set_ylabel("joint angle (rad)")
        ax_force.set_xlabel("time (s)")
        ax_joint.set_xlabel("time (s)")
    axes[0][0].legend(loc="upper left", fontsize=7, ncol=len(finger_names), title="thick: solver, thin: sensor",
                      title_fontsize=7)
    axes[0][1].legend(handles=[Line2D([], [], color="k", lw=1.2, label="q_obs (measured)"),
                               Line2D([], [], color="k", lw=0.9, ls="--", label="q_cmd (commanded)")],
                      loc="upper left", fontsize=7)
    fig.tight_layout()
    fig.savefig(png_path, dpi=110)
    plt.close(fig)
    return png_path
