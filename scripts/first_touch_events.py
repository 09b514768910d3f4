"""Where one controller's over-force comes from, finger by finger, on a dataset's episodes under `reforce eval`'s
perturbation suite: for every over-force episode, each finger that reached its object's threshold, whether that was
its first sample in contact (an impact: free one control step before), the force at the crossing and its rise, and
the flexion command's lead over the observed joints one step before (``reforce_core.evaluation.over_force``).
For example (the figures of docs/lab_notes.md, "Impacts, a wider shift suite, and fast contact timing"):
    PYTHONPATH=. .venv/bin/python scripts/first_touch_events.py data/val_v3_3000 --split val --episodes 3000 \\
        --controller reforce --perturbation joint_offset
Forces N, angles rad (the lead is the largest over the finger's flexion joints).
"""
from __future__ import annotations

import argparse
import json
import shlex
import sys

import numpy as np
from tqdm import tqdm

from reforce_core.controllers.registry import make_controller
from reforce_core.data.storage import DatasetReader
from reforce_core.evaluation.evaluate import (
    EvalConfig,
    controller_options,
    hand_spec_for,
    select_episodes,
    sim_config_of,
)
from reforce_core.evaluation.over_force import over_force_events
from reforce_core.evaluation.rollout import rollout_batch, scenario_model
from reforce_core.evaluation.scenarios import FAMILIES, build_scenario, suite_perturbation


def episode_events(config: EvalConfig, controller_name: str, perturbation: str | None = None,
                   progress: bool = True) -> list[dict]:
    """One row per over-force episode of ``config``'s episodes (only those of ``perturbation`` when given): its
    index, object family, perturbation, whether its first crossing was at a first touch, and its finger events."""
    reader = DatasetReader(config.data)
    spec = hand_spec_for(reader)
    rate = float(reader.meta["control_rate_hz"])
    episodes, _ = select_episodes(reader, config.split, config.episodes, config.seed)
    controller = make_controller(controller_name, spec, **controller_options(controller_name, config, rate))
    rows = []
    for index in tqdm(episodes, desc="episodes", disable=not progress):
        drawn = suite_perturbation(config.suite, index, config.seed, spec.n_fingers)
        if perturbation is not None and drawn.family != perturbation:
            continue
        scenario = build_scenario(reader.read_episode(index), drawn, sim_config_of(reader.meta), spec,
                                  config.horizon_frames, config.reference_mode, config.metric_force, seed=config.seed)
        trace = rollout_batch(controller, [scenario], spec, [scenario_model(scenario, spec)])[0]
        trial = {"force_true": trace.force_true, "force": trace.force, "q_obs": trace.q_obs, "q_cmd": trace.q_cmd}
        events = over_force_events(trial, scenario.obj.force_threshold_n, spec, 1.0 / rate,
                                   scenario.timeline_s["squeeze_end"], scenario.timeline_s["hold_end"])
        if not events:
            continue
        first = min(e.crossing_step for e in events)
        rows.append({"episode_index": int(index), "object_family": scenario.object_family,
                     "perturbation": drawn.family, "threshold_n": float(scenario.obj.force_threshold_n),
                     "at_first_touch": any(e.first_sample for e in events if e.crossing_step == first),
                     "events": [e.to_dict() for e in events]})
    return rows


def summary(rows: list[dict]) -> dict:
    """Counts and medians over the episodes' first crossings (an impact: the first-touch finger that went over
    first)."""
    impacts = []
    for r in rows:
        first = min(e["crossing_step"] for e in r["events"])
        impacts += [e for e in r["events"] if e["crossing_step"] == first and e["first_sample"]][:1]

    def median(values):
        return float(np.median(values)) if values else float("nan")

    return {"over_force_episodes": len(rows), "at_first_touch": len(impacts),
            "median_force_at_first_touch_n": median([e["true_at_crossing_n"] for e in impacts]),
            "median_lead_at_first_touch_rad": median([e["lead_rad"] for e in impacts]),
            "by_perturbation": {p: [sum(r["perturbation"] == p and r["at_first_touch"] for r in rows),
                                    sum(r["perturbation"] == p for r in rows)] for p in FAMILIES}}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("data", help="dataset folder")
    parser.add_argument("--split", default="test")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--controller", default="reforce", help="replay, admittance or reforce (default reforce)")
    parser.add_argument("--perturbation", choices=FAMILIES, default=None, help="only this perturbation family")
    parser.add_argument("--suite", default="default", help="perturbation suite (default default)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", default=None, help="write the rows and the summary here")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    command = "scripts/first_touch_events.py " + shlex.join(sys.argv[1:] if argv is None else argv)
    config = EvalConfig(data=args.data, split=args.split, episodes=args.episodes, controllers=(args.controller,),
                        suite=args.suite, seed=args.seed)
    rows = episode_events(config, args.controller, args.perturbation, progress=not args.quiet)
    for r in rows:
        for e in r["events"]:
            print(f"episode {r['episode_index']:5d} {r['object_family']:9s} {r['perturbation']:12s} {e['finger']:6s} "
                  f"{'first touch' if e['first_sample'] else 'in contact '} {e['phase']:10s} "
                  f"{e['true_before_n']:5.2f} -> {e['true_at_crossing_n']:5.2f} N (threshold {r['threshold_n']:.1f}), "
                  f"lead {e['lead_rad']:+.3f} rad")
    result = summary(rows)
    print(json.dumps(result, indent=1))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"command": command, "summary": result, "episodes": rows}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
