"""Issue 17's quality goal, every criterion, checked on written results (``reforce eval`` and ``reforce shift-suite``
JSON).

The goal, as the issue states it for the paper-scale held-out set and, item 8, for every shift set:

* E_F at most 0.80 x tuned admittance's and at most 0.6 x replay's;
* force-safe successes at least admittance's;
* over-force episodes at most admittance's;
* severe missing-contact episodes at most admittance's;
* objects held at least admittance's.

A result without a controller a criterion needs (a shift suite run with ``--controllers admittance,reforce`` has no
replay) leaves that criterion *not measured*, which is not *met*: a set meets the goal only when every criterion was
measured and holds. ``check_results`` reads both layouts: an ``eval`` JSON is one set, a ``shift-suite`` JSON one
per entry of ``sets``.
"""
from __future__ import annotations

import gzip
import json
from dataclasses import dataclass
from pathlib import Path

MAX_EF_RATIO_TO_ADMITTANCE = 0.80
MAX_EF_RATIO_TO_REPLAY = 0.6


@dataclass(frozen=True)
class Criterion:
    """One line of the goal. ``metric``: the key in a controller's results (or ``reforce_over_<baseline>``, the
    paired E_F ratio); ``baseline``: the controller it is compared with; ``bound``: a fixed bound on a ratio (None:
    compared with the baseline's own count); ``higher_is_better``: for counts, the side ReForce must be on."""

    name: str
    metric: str
    baseline: str
    bound: float | None = None
    higher_is_better: bool = False

    def describe(self) -> str:
        if self.bound is not None:
            return f"{self.name} <= {self.bound:g}"
        return f"{self.name} {'>=' if self.higher_is_better else '<='} {self.baseline}'s"


GOAL: tuple[Criterion, ...] = (
    Criterion("E_F / admittance", "reforce_over_admittance", "admittance", bound=MAX_EF_RATIO_TO_ADMITTANCE),
    Criterion("E_F / replay", "reforce_over_replay", "replay", bound=MAX_EF_RATIO_TO_REPLAY),
    Criterion("force-safe successes", "force_safe_success", "admittance", higher_is_better=True),
    Criterion("over-force episodes", "over_force", "admittance"),
    Criterion("severe missing contact", "severe_missing_contact", "admittance"),
    Criterion("objects held", "held", "admittance", higher_is_better=True),
)


@dataclass(frozen=True)
class CriterionResult:
    """``reforce`` and ``baseline``: ReForce's figure and the one it is held to (the bound for a ratio); ``met``:
    None when the result lacks what the criterion needs; ``interval``: the 95 % paired-bootstrap interval, when the
    result has it, of the E_F ratio (``reforce_over_<baseline>_ci95``) or, for a count, of ReForce's count minus the
    baseline's (episodes; ``reforce_minus_admittance``). It does not change ``met``: the goal compares the point
    values."""

    criterion: Criterion
    reforce: float | None
    baseline: float | None
    met: bool | None
    interval: tuple[float, float] | None = None

    def cell(self) -> str:
        """'0.758 yes [0.731, 0.786]', '95 / 99 NO [-9, +1]' (with the interval when there is one), or
        'not measured'."""
        if self.met is None:
            return "not measured"
        verdict = "yes" if self.met else "NO"
        if self.criterion.bound is not None:
            spread = "" if self.interval is None else f" [{self.interval[0]:.3f}, {self.interval[1]:.3f}]"
            return f"{self.reforce:.3f} {verdict}{spread}"
        spread = "" if self.interval is None else f" [{self.interval[0]:+.0f}, {self.interval[1]:+.0f}]"
        return f"{self.reforce:g} / {self.baseline:g} {verdict}{spread}"


def check_set(result: dict) -> list[CriterionResult]:
    """Every criterion of GOAL on one set's results: a dict with ``controllers`` (name → metrics) and the
    ``reforce_over_<baseline>`` ratios, as ``reforce eval`` and each ``reforce shift-suite`` set write them."""
    controllers = result.get("controllers")
    if not isinstance(controllers, dict):
        raise ValueError("a result needs a 'controllers' mapping (reforce eval / shift-suite JSON)")
    if "reforce" not in controllers:
        raise ValueError(f"the result has no 'reforce' controller (has {', '.join(sorted(controllers)) or 'none'})")
    checked = []
    for criterion in GOAL:
        if criterion.baseline not in controllers:
            checked.append(CriterionResult(criterion, None, None, None))
            continue
        if criterion.bound is not None:
            value = result.get(criterion.metric)
            if value is None:
                raise ValueError(f"the result has controller '{criterion.baseline}' but no '{criterion.metric}'")
            interval = result.get(f"{criterion.metric}_ci95")
            checked.append(CriterionResult(criterion, float(value), criterion.bound, float(value) <= criterion.bound,
                                           tuple(interval) if interval else None))
            continue
        ours = float(controllers["reforce"][criterion.metric])
        theirs = float(controllers[criterion.baseline][criterion.metric])
        met = ours >= theirs if criterion.higher_is_better else ours <= theirs
        difference = (result.get(f"reforce_minus_{criterion.baseline}") or {}).get(criterion.metric)
        interval = tuple(difference["ci95"]) if difference else None
        checked.append(CriterionResult(criterion, ours, theirs, met, interval))
    return checked


def set_meets_goal(checked: list[CriterionResult]) -> bool:
    """True only when every criterion was measured and holds."""
    return all(c.met is True for c in checked)


def load_result(path: str | Path) -> dict:
    """A results JSON, gzipped (``.gz``) or not, with a clear error for a missing or corrupt file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no results file {path}")
    opener = gzip.open if path.suffix == ".gz" else open
    try:
        with opener(path, "rt") as f:
            return json.load(f)
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{path} is not a readable results JSON: {err}") from None


def check_results(data: dict) -> dict[str, list[CriterionResult]]:
    """Set name → its checked criteria: one entry per shift set, or ``all`` for an ``eval`` result."""
    if isinstance(data.get("sets"), dict):
        return {name: check_set(result) for name, result in data["sets"].items()}
    return {"all": check_set(data)}


def format_markdown(rows: list[tuple[str, str, list[CriterionResult]]]) -> str:
    """A markdown table: one line per (source, set) with every criterion and whether the set meets the goal."""
    header = "| source | set | " + " | ".join(c.describe() for c in GOAL) + " | goal met |"
    lines = [header, "|" + "---|" * (len(GOAL) + 3)]
    for source, name, checked in rows:
        lines.append(f"| {source} | {name} | " + " | ".join(c.cell() for c in checked)
                     + f" | {'yes' if set_meets_goal(checked) else 'no'} |")
    met = sum(set_meets_goal(checked) for _, _, checked in rows)
    lines.append("")
    if any(c.interval is not None for _, _, checked in rows for c in checked):
        lines.append("[low, high]: 95 % paired-bootstrap interval of the E_F ratio, and of ReForce's count minus "
                     "admittance's (episodes).")
    lines.append(f"{met} of {len(rows)} sets meet every criterion.")
    for i, criterion in enumerate(GOAL):
        measured = [checked[i] for _, _, checked in rows if checked[i].met is not None]
        lines.append(f"- {criterion.describe()}: met on {sum(c.met for c in measured)} of {len(measured)} measured"
                     + (f" ({len(rows) - len(measured)} not measured)" if len(measured) < len(rows) else ""))
    return "\n".join(lines)
