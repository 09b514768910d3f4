"""``reforce make-task-demos`` and ``reforce eval-learned``: the learned-reference tasks (paper Table 2)."""
from __future__ import annotations

import json
import shlex
import sys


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


def _eval_learned(args) -> int:
    from reforce_core.evaluation.learned import LearnedEvalConfig, evaluate_learned, format_table, write_json

    config = LearnedEvalConfig(task=args.task, trials=args.trials, compositions=tuple(args.compositions),
                               seed=args.seed, suite=args.suite, force_cap_n=args.force_cap,
                               history_source=args.history_source, query_rate_hz=args.query_rate,
                               recency=args.recency, act_checkpoint=args.act_checkpoint,
                               reforce_checkpoint=args.checkpoint, workers=args.workers)
    results = evaluate_learned(config, progress=not args.quiet)
    results["command"] = "reforce " + shlex.join(sys.argv[1:])
    cap = "none" if config.force_cap_n is None else f"{config.force_cap_n:g} N"
    print(f"task {config.task} (threshold {results['force_threshold_n']:g} N), {config.trials} trials per "
          f"composition, suite {config.suite}, seed {config.seed}, force cap {cap}, history {config.history_source}, "
          f"ACT {config.act_checkpoint_path}")
    print(format_table(results))
    missed = {name: row["missed_query_deadlines"] for name, row in results["compositions"].items()}
    print(f"missed ACT query deadlines: {missed}")
    if args.json:
        print(f"wrote {write_json(results, args.json)}")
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

    from reforce_core.act.ensembling import DEFAULT_RECENCY
    from reforce_core.act.runtime import DEFAULT_QUERY_RATE_HZ, HISTORY_SOURCES
    from reforce_core.evaluation.learned import COMPOSITIONS
    from reforce_core.evaluation.scenarios import SUITES

    p = sub.add_parser("eval-learned", help="Table 2: the ACT reference policy alone, + admittance, + ReForce",
                       description="Closed-loop MuJoCo evaluation with the task's ACT policy as the source of "
                                   "(q*, F*): replayed alone, through the admittance controller, and through "
                                   "ReForce, on held-out task worlds under the default suite's perturbations. "
                                   "Prints the paper's Table 2 layout with 95 %% intervals.")
    p.add_argument("--task", choices=TASK_NAMES, required=True)
    p.add_argument("--trials", type=int, default=20, help="trials per composition (default 20)")
    p.add_argument("--compositions", nargs="+", choices=tuple(COMPOSITIONS), default=list(COMPOSITIONS))
    p.add_argument("--force-cap", type=float, default=None,
                   help="per-finger force cap (N) of the live loop for every composition (default none)")
    p.add_argument("--suite", choices=SUITES, default="default", help="perturbation suite (default: default)")
    p.add_argument("--seed", type=int, default=0, help="seed of the worlds and perturbations (default 0)")
    p.add_argument("--history-source", choices=HISTORY_SOURCES, default="commanded",
                   help="what the ACT history is built from (default commanded)")
    p.add_argument("--query-rate", type=float, default=DEFAULT_QUERY_RATE_HZ,
                   help=f"ACT queries per second (Hz, default {DEFAULT_QUERY_RATE_HZ:g})")
    p.add_argument("--recency", type=float, default=DEFAULT_RECENCY,
                   help=f"temporal-ensembling recency m: weight exp(-m * age) (default {DEFAULT_RECENCY:g}; "
                        "negative weighs the oldest most, like LeRobot)")
    p.add_argument("--act-checkpoint", default=None, help="ACT checkpoint (default models/act_<task>.pt)")
    p.add_argument("--checkpoint", default=None, help="ReForce tracker checkpoint (default the shipped one)")
    p.add_argument("--workers", type=int, default=1, help="parallel worker processes (default 1)")
    p.add_argument("--json", default=None, help="write the results here")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_eval_learned)


__all__ = ["register"]
