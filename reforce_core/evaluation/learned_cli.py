"""``reforce make-task-demos`` and ``reforce eval-learned``: the learned-reference tasks (paper Table 2)."""
from __future__ import annotations

import json
import shlex
import sys
from pathlib import Path


def _make_task_demos(args) -> int:
    from reforce_core.data.storage import write_dataset
    from reforce_core.evaluation.tasks import generate_task_demos, task_spec
    from reforce_core.hand import load_hand_spec

    spec = load_hand_spec()
    task = task_spec(args.task)
    records, summary = generate_task_demos(task, args.demos, spec, base_seed=args.seed, progress=not args.quiet)
    config = task.generator_config()
    write_dataset(args.out, records, meta_extra={"task": task.name, "demo_summary": summary}, hand_spec=spec,
                  base_seed=args.seed, generator_config=config.to_dict(), physics_rate_hz=config.physics_rate_hz,
                  check_splits=False)
    print(f"{args.out}: {len(records)} {task.name} demonstrations (force-safe successes of {summary['attempts']} "
          f"attempts; rejected {json.dumps(summary['rejected'])})")
    return 0


def register(sub) -> None:
    from reforce_core.evaluation.tasks import TASK_NAMES

    p = sub.add_parser("make-task-demos", help="demonstrations of a learned-reference task (paper cup, tongs)",
                       description="Simulate the project's force-regulated demonstrator on the task's object and "
                                   "keep the first N force-safe successful demonstrations as a dataset folder "
                                   "(what `reforce train-act --data` reads).")
    p.add_argument("--task", choices=TASK_NAMES, required=True)
    p.add_argument("--demos", type=int, default=40, help="demonstrations to keep (default 40)")
    p.add_argument("--out", required=True, help="dataset folder")
    p.add_argument("--seed", type=int, default=0, help="base seed of the attempts (default 0)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_make_task_demos)


__all__ = ["register", "json", "shlex", "sys", "Path"]
