"""Compare one controller of a ``reforce eval --json`` result with one of another, episode by episode.

Two runs of the same episodes (same dataset, split, suite and seed) can hold a controller each under different
options, e.g. the shipped ReForce of an earlier run and admittance with ``--reference-delay`` of a new one. This
pairs them by episode and prints what ``reforce eval`` prints for ReForce against admittance: both controllers'
figures, the E_F ratio with its 95 % paired-bootstrap interval, and the count differences with theirs
(``reforce_core.evaluation.evaluate``). Runs of different episodes are refused. For example
    PYTHONPATH=. .venv/bin/python scripts/compare_runs.py \\
        docs/results/force_safety/heldout14605_s20.json.gz:reforce \\
        docs/results/force_safety/session23/heldout14605_adm8_ref4.json.gz:admittance
"""
from __future__ import annotations

import argparse
import json
import sys

from reforce_core.evaluation.evaluate import (
    format_count_differences,
    paired_count_differences,
    paired_ratio,
    paired_ratio_interval,
)
from reforce_core.evaluation.metrics import EpisodeOutcome
from reforce_core.evaluation.quality_goal import load_result

SAME_EPISODES_KEYS = ("split", "suite", "seed", "reference_mode", "horizon_frames", "metric_force")


def side(text: str) -> tuple[str, str]:
    """'RESULT.json[.gz]:CONTROLLER' -> (path, controller)."""
    path, sep, controller = text.rpartition(":")
    if not sep or not path or not controller:
        raise argparse.ArgumentTypeError(f"give RESULT.json:CONTROLLER, got {text!r}")
    return path, controller


def outcomes_of(result: dict, controller: str, label: str, source: str) -> list[EpisodeOutcome]:
    rows = [o for o in result.get("outcomes", []) if o["controller"] == controller]
    if not rows:
        names = sorted({o["controller"] for o in result.get("outcomes", [])})
        raise ValueError(f"{source} has no per-episode outcomes of {controller!r} (it has: {', '.join(names) or 'none'})")
    return [EpisodeOutcome.from_dict({**o, "controller": label}) for o in rows]


def check_same_episodes(first: dict, second: dict, sources: tuple[str, str]) -> None:
    """Refuse two runs whose episodes or perturbations differ (the pairing would mean nothing)."""
    for key in SAME_EPISODES_KEYS:
        a, b = first["config"].get(key), second["config"].get(key)
        if a != b:
            raise ValueError(f"{sources[0]} and {sources[1]} differ in {key}: {a!r} against {b!r}")
    episodes = [r["dataset"]["evaluated_episodes"] for r in (first, second)]
    if episodes[0] != episodes[1]:
        raise ValueError(f"{sources[0]} and {sources[1]} evaluated different episodes "
                         f"({len(episodes[0])} and {len(episodes[1])})")


def summary(result: dict, controller: str) -> str:
    """The controller's figures as ``reforce eval`` summarised them in ``result``."""
    s = result["controllers"][controller]
    return (f"E_F {s['e_f_n']:.4f} N, successes {s['force_safe_success']}, over-force {s['over_force']}, severe "
            f"missing {s['severe_missing_contact']}, held {s['held']} of {s['episodes']} ({s['sim_failed']} failed)")


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="compare_runs", description=__doc__.splitlines()[0])
    parser.add_argument("first", type=side, help="RESULT.json[.gz]:CONTROLLER, the numerator (e.g. ...:reforce)")
    parser.add_argument("second", type=side, help="RESULT.json[.gz]:CONTROLLER, the denominator (e.g. ...:admittance)")
    parser.add_argument("--json", help="write the comparison here")
    args = parser.parse_args(argv)
    (path_a, name_a), (path_b, name_b) = args.first, args.second
    try:
        result_a, result_b = load_result(path_a), load_result(path_b)
        check_same_episodes(result_a, result_b, (path_a, path_b))
        labels = (f"{name_a} ({path_a})", f"{name_b} ({path_b})")
        outcomes = outcomes_of(result_a, name_a, "first", path_a) + outcomes_of(result_b, name_b, "second", path_b)
    except (OSError, ValueError, KeyError) as err:
        parser.error(str(err))
    ratio = paired_ratio(outcomes, "first", "second")
    interval = paired_ratio_interval(outcomes, "first", "second")
    differences = paired_count_differences(outcomes, "first", "second")
    for label, result, name in zip(labels, (result_a, result_b), (name_a, name_b)):
        print(f"{label}: {summary(result, name)}")
    print(f"E_F ratio first / second = {ratio:.3f} (95 % paired bootstrap over episodes: "
          f"{interval[0]:.3f}-{interval[1]:.3f})")
    print("first - second, episodes (95 % paired bootstrap): " + format_count_differences(differences))
    if args.json:
        with open(args.json, "w") as out:
            json.dump({"first": labels[0], "second": labels[1], "e_f_ratio": ratio, "e_f_ratio_ci95": interval,
                       "first_minus_second": differences}, out, indent=1)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
