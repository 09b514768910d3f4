"""``reforce make-act-demos``: a task's ACT training demonstrations through the human path.

    reforce make-act-demos --task tongs --demos 40 --bags-out runs/human_bags/tongs --out runs/act_demos/tongs

1. The project's force-regulated demonstrator performs the task until ``--demos`` force-safe
   successes (``reforce_core.evaluation.tasks.generate_task_demos``): what the person intended.
2. The synthetic operator re-performs each one as a glove-wearing person would have recorded it
   (``make_human_bag``: glove skeleton at 90 Hz with noise and latency, raw FSR counts at 100 Hz,
   the FSR calibration and the operator's retargeting config beside it), one human bag per demo.
3. Each human bag becomes (q*, F*) on the 100 Hz control clock exactly as the live graph would
   make it (``reference_of_human_bag``: glove conversion, retargeting, FSR calibration).
4. The dataset at ``--out`` holds, per demo, the retargeted joints as ``q_cmd`` (and ``q_obs``)
   and the calibrated forces as ``force`` (and ``force_true``), with the demo's task timeline in
   ``params``: what ``reforce train-act --data`` trains on, as the paper trains ACT on the
   retargeted joints and calibrated forces.

Lives in reforce_ros because reading and writing bags goes through the wire contract.
"""
from __future__ import annotations

import json
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from reforce_core.data.episode import EpisodeRecord
from reforce_core.data.storage import write_dataset
from reforce_core.evaluation.tasks import TASK_NAMES, generate_task_demos, task_spec
from reforce_core.hand import load_hand_spec
from reforce_ros.bag_pipeline import reference_of_human_bag
from reforce_ros.human_bag_cli import DEFAULT_RETARGET_CONFIG, make_human_bag


def human_demo_record(robot_demo: EpisodeRecord, q_ref: np.ndarray, force_ref: np.ndarray, bag: Path) -> EpisodeRecord:
    """The demo as the human path gives it: retargeted joints [T, J] rad, calibrated forces [T, F] N."""
    n = q_ref.shape[0]
    pose = np.tile(np.array([0, 0, 0, 1, 0, 0, 0], dtype=np.float32), (n, 1))
    phase = np.resize(robot_demo.phase, n)
    params = dict(robot_demo.params, human_bag=str(bag),
                  reference_source="human bag -> glove conversion -> retargeting, FSR calibration")
    return replace(robot_demo, q_obs=q_ref.astype(np.float32), q_cmd=q_ref.astype(np.float32),
                   force=force_ref.astype(np.float32), force_true=force_ref.astype(np.float32), palm_pose=pose,
                   object_pose=pose.copy(), phase=phase, params=params)


def make_act_demos(task_name: str, count: int, bags_out: Path, out: Path, seed: int = 0,
                   progress: bool = True, retarget_config: str = DEFAULT_RETARGET_CONFIG) -> dict:
    """The task's demonstrations through the human path (module docstring); ``retarget_config``: the
    retargeting config each operator is calibrated from (the shipped ACT policies were trained with
    ``config/retarget/xhand_right_vector.yaml``). Returns a JSON-ready report."""
    spec = load_hand_spec()
    task = task_spec(task_name)
    robot_demos, summary = generate_task_demos(task, count, spec, base_seed=seed, progress=progress)
    bags_out.mkdir(parents=True, exist_ok=True)
    records, gaps = [], []
    with tempfile.TemporaryDirectory() as tmp:
        robot_dir = Path(tmp) / "robot_demos"
        write_dataset(robot_dir, robot_demos, hand_spec=spec, base_seed=seed,
                      generator_config=task.generator_config().to_dict(), check_splits=False)
        for demo in tqdm(robot_demos, desc=f"human bags {task.name}", unit="demo", disable=not progress):
            bag = bags_out / f"{task.name}_{demo.episode_index:03d}"
            make_human_bag(bag, data=str(robot_dir), episode_index=demo.episode_index, spec=spec,
                           retarget_config=retarget_config)
            reference = reference_of_human_bag(bag, spec, demo.control_rate_hz)
            records.append(human_demo_record(demo, reference.q_ref, reference.force_ref, bag))
            steps = min(reference.q_ref.shape[0], demo.n_steps)
            gaps.append(float(np.mean(np.abs(reference.q_ref[:steps] - demo.q_cmd[:steps]))))
    write_dataset(out, records, meta_extra={"task": task.name, "demo_summary": summary,
                                            "reference_source": "human bags (synthetic operator) through the "
                                                                "retargeting path"},
                  hand_spec=spec, base_seed=seed, generator_config=task.generator_config().to_dict(),
                  check_splits=False)
    return {"task": task.name, "demos": len(records), "attempts": summary["attempts"],
            "retarget_config": str(retarget_config),
            "mean_retargeting_gap_rad": float(np.mean(gaps)), "bags": str(bags_out), "out": str(out)}


def _make_act_demos(args) -> int:
    report = make_act_demos(args.task, args.demos, Path(args.bags_out), Path(args.out), args.seed,
                            progress=not args.quiet, retarget_config=args.retarget_config)
    print(json.dumps(report))
    return 0


def register(sub) -> None:
    p = sub.add_parser("make-act-demos", help="a task's ACT demonstrations through human bags and retargeting",
                       description="Force-safe task demonstrations, re-performed by the synthetic operator as "
                                   "human bags (glove skeleton + FSR counts), turned into (q*, F*) by the "
                                   "retargeting path; writes the dataset `reforce train-act --data` reads.")
    p.add_argument("--task", choices=TASK_NAMES, required=True)
    p.add_argument("--demos", type=int, default=40, help="demonstrations (default 40)")
    p.add_argument("--bags-out", required=True, help="folder for the human bags (one per demonstration)")
    p.add_argument("--out", required=True, help="dataset folder to write")
    p.add_argument("--seed", type=int, default=0, help="base seed of the demonstrator's attempts (default 0)")
    p.add_argument("--retarget-config", default=DEFAULT_RETARGET_CONFIG,
                   help=f"retargeting config to calibrate each operator from (default {DEFAULT_RETARGET_CONFIG}; "
                        "the shipped ACT policies were trained with config/retarget/xhand_right_vector.yaml)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_make_act_demos)
