"""Retargeting configs compared on the human path: joint error against the operator, and what the controllers make of it.

For each episode the synthetic operator records one human bag (glove skeleton with noise and latency, FSR
counts; ``reforce make-human-bag``); each config (a retargeting YAML: objective, filter, ...) is calibrated
for that operator and the bag is retargeted with it as the live graph does (``reference_of_human_bag``).

- Joint error: mean |q* - q_operator| (rad) over steps and joints, q_operator the demonstration's commanded
  joints 25 ms late (the glove's latency, which no retargeter can remove), and the jitter, mean |second
  difference of q*| (rad per step squared).
- With ``--controllers``: every bag translated offline with each controller under each config
  (``reforce translate``), mean E_F and the safety counts summed over the bags.

Choose on a validation split; a held-out split only reports. Writes ``OUT/study.json`` and prints a table:

    PYTHONPATH=. .venv/bin/python scripts/retarget_study.py --data data/val_v3_3000 --split val \\
        --episodes $(seq -s, 0 125 2875) --configs config/retarget/xhand_right_vector.yaml,config/retarget/xhand_right.yaml \\
        --controllers replay,admittance,reforce --out runs/retarget_study_val
"""
from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import numpy as np
from tqdm import tqdm

from reforce_core.data.storage import DatasetReader
from reforce_core.hand import load_hand_spec
from reforce_core.human.synthetic_operator import SyntheticOperatorConfig
from reforce_core.parallel import ParallelConfig
from reforce_ros.bag_pipeline import reference_of_human_bag, translate_bags
from reforce_ros.human_bag_cli import RETARGET_FILE, make_human_bag, operator_retarget_config

GLOVE_LATENCY_S = SyntheticOperatorConfig().glove.latency_s


def joint_error(q_ref: np.ndarray, q_operator: np.ndarray, rate_hz: float) -> tuple[np.ndarray, float]:
    """(mean |q* - q_operator(t - latency)| per joint [J] rad, mean |second difference of q*| rad)."""
    t = np.arange(len(q_operator)) / rate_hz
    late = np.stack([np.interp(t - GLOVE_LATENCY_S, t, q_operator[:, j]) for j in range(q_operator.shape[1])], 1)
    n = min(len(q_ref), len(late))
    return np.abs(q_ref[:n] - late[:n]).mean(axis=0), float(np.abs(np.diff(q_ref, 2, axis=0)).mean())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True, help="dataset folder the episodes come from")
    parser.add_argument("--split", required=True, choices=("train", "val", "test"))
    parser.add_argument("--episodes", required=True, help="comma-separated episode indices")
    parser.add_argument("--configs", required=True, help="comma-separated retargeting YAMLs")
    parser.add_argument("--controllers", default="", help="comma-separated, from replay, admittance, reforce")
    parser.add_argument("--out", required=True, help="new folder for the bags, translations and study.json")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    spec = load_hand_spec()
    episodes = [int(e) for e in args.episodes.split(",") if e]
    configs = [c for c in args.configs.split(",") if c]
    controllers = [c for c in args.controllers.split(",") if c]
    out = Path(args.out)
    if out.exists():
        raise SystemExit(f"{out} exists; choose a new folder")
    reader = DatasetReader(args.data)
    rate = float(reader.meta["control_rate_hz"])
    names = [Path(c).stem for c in configs]
    if len(set(names)) != len(names):
        raise SystemExit("two configs share a file name")
    study: dict = {"data": args.data, "split": args.split, "episodes": episodes, "configs": dict(zip(names, configs)),
                   "glove_latency_s": GLOVE_LATENCY_S, "joint_error": {}, "controllers": {}}
    for name, path in zip(names, configs):
        (out / name / "bags").mkdir(parents=True)
    for episode in tqdm(episodes, desc="human bags", unit="episode"):
        first = out / names[0] / "bags" / f"ep{episode}"
        make_human_bag(first, data=args.data, split=args.split, episode_index=episode, spec=spec,
                       retarget_config=configs[0])
        for name, path in zip(names[1:], configs[1:]):   # the same recording, another config beside it
            bag = out / name / "bags" / f"ep{episode}"
            shutil.copytree(first, bag)
            operator_retarget_config(path, SyntheticOperatorConfig().hand, spec).to_yaml(bag / RETARGET_FILE)
    for name in names:
        errors, jitters = [], []
        for episode in episodes:
            q_ref = reference_of_human_bag(out / name / "bags" / f"ep{episode}", spec, rate).q_ref
            error, jitter = joint_error(q_ref, reader.read_episode(episode).q_cmd, rate)
            errors.append(error)
            jitters.append(jitter)
        per_joint = np.mean(errors, axis=0)
        study["joint_error"][name] = {"mean_rad": float(per_joint.mean()), "per_joint_rad": per_joint.tolist(),
                                      "jitter_rad": float(np.mean(jitters))}
        for controller in controllers:
            summary = translate_bags(sorted((out / name / "bags").iterdir()), out / name / controller, controller,
                                     parallel=ParallelConfig(workers=args.workers), progress=True)
            metrics = [b["metrics"] for b in summary["bags"]]
            study["controllers"].setdefault(name, {})[controller] = {
                "e_f_n": summary["e_f_n"], "force_safe_success": sum(m["success"] for m in metrics),
                "held": sum(m["held"] for m in metrics), "over_force": sum(m["over_force"] for m in metrics),
                "severe_missing_contact": sum(m["severe_missing"] for m in metrics), "bags": len(metrics),
                "sim_failed": summary["sim_failed"]}
    (out / "study.json").write_text(json.dumps(study, indent=1) + "\n")
    print(f"{len(episodes)} episodes of {args.data} ({args.split}); joint error against the operator "
          f"{GLOVE_LATENCY_S * 1e3:.0f} ms late")
    for name in names:
        row = study["joint_error"][name]
        print(f"  {name}: mean |q* - q_operator| {row['mean_rad']:.4f} rad, jitter {row['jitter_rad']:.4f} rad")
        for controller, m in study["controllers"].get(name, {}).items():
            print(f"    {controller:10s} E_F {m['e_f_n']:.4f} N, successes {m['force_safe_success']}, held {m['held']}, "
                  f"over-force {m['over_force']}, severe missing {m['severe_missing_contact']} (of {m['bags']})")
    print(f"wrote {out / 'study.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
