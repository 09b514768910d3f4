"""Where a controller's force error is made: the error summed by phase of each finger's reference.

E_F averages |F - F_ref| over every step and finger. Two controllers with the same E_F can lose it in
different places: one presses too hard in the hold, another is late at the onset. Each finger's steps
are split by its own reference F_ref (the demonstration's instantaneous force, the metric's reference):

- ``no_contact``: a finger whose reference never goes above the contact threshold (every step);
- ``before``: the steps before the reference's first contact;
- ``onset``: the first ``onset_s`` seconds from that contact;
- ``hold``: from there to the reference's last contact;
- ``release``: the ``release_s`` seconds after the last contact;
- ``after``: the rest.

Per controller and phase, the sums (over steps and fingers, N·steps) of |F - F_ref|, of the excess
max(F - F_ref, 0) and of the deficit max(F_ref - F, 0), and the number of finger-steps. Sums, not
means, so that the phases add up to the whole error and chunks computed by separate workers merge.
"""
from __future__ import annotations

import numpy as np

from reforce_core.evaluation.metrics import CONTACT_THRESHOLD_N

PHASES = ("no_contact", "before", "onset", "hold", "release", "after")
DEFAULT_ONSET_S = 0.2
DEFAULT_RELEASE_S = 0.2
SUMS = ("abs_n", "over_n", "under_n", "steps")


def reference_phases(force_ref: np.ndarray, control_rate_hz: float, onset_s: float = DEFAULT_ONSET_S,
                     release_s: float = DEFAULT_RELEASE_S, threshold_n: float = CONTACT_THRESHOLD_N) -> np.ndarray:
    """[T, F] index into ``PHASES`` of every step and finger of ``force_ref`` [T, F] (N)."""
    force_ref = np.asarray(force_ref, dtype=float)
    if force_ref.ndim != 2:
        raise ValueError(f"force_ref must be [T, F], got shape {force_ref.shape}")
    if not (control_rate_hz > 0 and onset_s >= 0 and release_s >= 0):
        raise ValueError(f"need control_rate_hz > 0 and onset_s, release_s >= 0, got {control_rate_hz}, "
                         f"{onset_s}, {release_s}")
    steps = len(force_ref)
    onset_steps, release_steps = round(onset_s * control_rate_hz), round(release_s * control_rate_hz)
    phase = np.full(force_ref.shape, PHASES.index("no_contact"), dtype=int)
    for finger in range(force_ref.shape[1]):
        touching = force_ref[:, finger] > threshold_n
        if not touching.any():
            continue
        first = int(np.argmax(touching))
        last = steps - 1 - int(np.argmax(touching[::-1]))
        hold_from, after_from = min(first + onset_steps, steps), min(last + 1 + release_steps, steps)
        column = phase[:, finger]
        column[:first] = PHASES.index("before")
        column[first:hold_from] = PHASES.index("onset")
        column[hold_from:last + 1] = PHASES.index("hold")
        column[last + 1:after_from] = PHASES.index("release")
        column[after_from:] = PHASES.index("after")
    return phase


def phase_error_sums(force: np.ndarray, force_ref: np.ndarray, phase: np.ndarray) -> dict[str, dict[str, float]]:
    """Per phase name, the sums of |F - F_ref|, max(F - F_ref, 0), max(F_ref - F, 0) (N·steps) and the
    finger-step count, for ``force`` and ``force_ref`` [T, F] (N) and ``phase`` [T, F] (``reference_phases``).
    A rollout that ended early (``force`` shorter) counts only the steps it has."""
    force, force_ref, phase = (np.asarray(force, dtype=float), np.asarray(force_ref, dtype=float),
                               np.asarray(phase))
    steps = min(len(force), len(force_ref), len(phase))
    error = force[:steps] - force_ref[:steps]
    phase = phase[:steps]
    sums = {}
    for index, name in enumerate(PHASES):
        here = phase == index
        sums[name] = {"abs_n": float(np.abs(error[here]).sum()), "over_n": float(np.clip(error[here], 0, None).sum()),
                      "under_n": float(np.clip(-error[here], 0, None).sum()), "steps": int(here.sum())}
    return sums


class PhaseErrorAccumulator:
    """``phase_error_sums`` added up per source (a controller); ``to_dict`` is JSON-ready and ``merge`` adds
    another accumulator's dict."""

    def __init__(self):
        self.sums: dict[str, dict[str, dict[str, float]]] = {}

    def add(self, name: str, sums: dict[str, dict[str, float]]) -> None:
        total = self.sums.setdefault(name, {phase: dict.fromkeys(SUMS, 0) for phase in PHASES})
        for phase in PHASES:
            for key in SUMS:
                total[phase][key] += sums[phase][key]

    def merge(self, data: dict) -> None:
        for name, sums in data.items():
            self.add(name, sums)

    def to_dict(self) -> dict:
        return {name: {phase: dict(values) for phase, values in sums.items()} for name, sums in self.sums.items()}


def format_phase_errors(sums: dict, first: str = "admittance", second: str = "reforce") -> str:
    """A table of the summed error per phase for every controller in ``sums`` (``PhaseErrorAccumulator.to_dict``),
    with excess / deficit, and ``second`` minus ``first`` where both are there (N·steps)."""
    names = list(sums)
    header = f"{'phase':<11} {'finger-steps':>12} " + " ".join(f"{n + ' |e| (over/under)':>34}" for n in names)
    both = first in sums and second in sums
    if both:
        header += f" {second + ' - ' + first:>22}"
    lines = [header, "-" * len(header)]
    for phase in (*PHASES, "total"):
        def value(name, key):
            return (sum(sums[name][p][key] for p in PHASES) if phase == "total" else sums[name][phase][key])
        row = f"{phase:<11} {int(value(names[0], 'steps')):>12d} "
        row += " ".join(f"{value(n, 'abs_n'):>12.1f} ({value(n, 'over_n'):>9.1f}/{value(n, 'under_n'):>9.1f})"
                        for n in names)
        if both:
            row += f" {value(second, 'abs_n') - value(first, 'abs_n'):>22.1f}"
        lines.append(row)
    return "\n".join(lines)
