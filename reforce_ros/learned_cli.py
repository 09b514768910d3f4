"""``reforce eval-learned-ros``: the learned-reference evaluation (Table 2) run through the ROS graph
(act_node -> controller node -> sim_driver_node) for a few trials, beside the same trials in process.
The work is ``reforce_ros.learned_graph``; this module imports no rclpy at load time."""
from __future__ import annotations


def _eval_learned_ros(args) -> int:
    import json
    from pathlib import Path

    from reforce_core.evaluation.cli import learned_cap_settings
    from reforce_core.evaluation.learned import LearnedEvalConfig
    from reforce_ros.learned_graph import evaluate_learned_via_ros, format_comparison

    config = LearnedEvalConfig(task=args.task, trials=args.trials, compositions=tuple(args.compositions),
                               seed=args.seed, suite=args.suite, history_source=args.history_source,
                               **learned_cap_settings(args), support_release_steps=args.support_release_steps,
                               act_checkpoint=args.act_checkpoint,
                               reforce_checkpoint=args.checkpoint)
    print(f"task {config.task}, {config.trials} trial(s) per composition, suite {config.suite}, seed {config.seed}: "
          f"ROS graph on domain {args.domain_id} at {args.real_time_factor:g}x real time "
          f"({'timer-driven driver' if args.no_lockstep else 'lockstep'}), then in process; force cap "
          f"{config.live_loop_config.describe_cap()}")
    results = evaluate_learned_via_ros(config, domain_id=args.domain_id, real_time_factor=args.real_time_factor,
                                       timeout_s=args.timeout, work_dir=args.work_dir, lockstep=not args.no_lockstep)
    print(format_comparison(results))
    if args.json:
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(results, indent=1) + "\n")
        print(f"wrote {path}")
    return 0


def register(sub) -> None:
    import argparse
    import os

    from reforce_core.act.runtime import HISTORY_SOURCES
    from reforce_core.evaluation.learned import COMPOSITIONS, DEFAULT_SUPPORT_RELEASE_STEPS
    from reforce_core.evaluation.scenarios import SUITES
    from reforce_core.evaluation.tasks import TASK_NAMES

    p = sub.add_parser("eval-learned-ros", help="eval-learned through the ROS graph for a few trials, beside the "
                                                "in-process run",
                       description="Run each trial and composition of the learned-reference evaluation through "
                                   "the ROS graph (act_node -> replay_controller | admittance_node | tracker_node "
                                   "-> sim_driver_node, simulation time, one process per trial) and the same "
                                   "trials in process; print both sets of Table 2 figures.")
    p.add_argument("--task", choices=TASK_NAMES, required=True)
    p.add_argument("--trials", type=int, default=2, help="trials per composition (default 2)")
    p.add_argument("--compositions", nargs="+", choices=tuple(COMPOSITIONS), default=list(COMPOSITIONS))
    p.add_argument("--suite", choices=SUITES, default="nominal",
                   help="perturbation suite without joint offsets (act_node adds none; default nominal)")
    p.add_argument("--seed", type=int, default=0, help="seed of the worlds (default 0)")
    p.add_argument("--history-source", choices=HISTORY_SOURCES, default="commanded")
    p.add_argument("--cap-preset", default=None, metavar="TASK|FILE",
                   help="the force cap and slow approach chosen for a task (config/force_cap/<TASK>.yaml or a preset "
                        "file), for the controller node, act_node and the in-process run alike (default none)")
    p.add_argument("--approach-rate", type=float, default=argparse.SUPPRESS,
                   help="act_node's slow approach where contact is expected (rad per control step, default 0 = off, "
                        "or the preset's)")
    p.add_argument("--support-release-steps", type=int, default=DEFAULT_SUPPORT_RELEASE_STEPS,
                   help="control steps the task's support softens over before it goes (written into the trial's "
                        f"scene file for sim_driver_node; default {DEFAULT_SUPPORT_RELEASE_STEPS}, eval-learned's)")
    p.add_argument("--act-checkpoint", default=None, help="ACT checkpoint (default models/act_<task>.pt)")
    p.add_argument("--checkpoint", default=None, help="ReForce tracker checkpoint (default the shipped one)")
    p.add_argument("--domain-id", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "0")),
                   help="DDS domain of the graphs (default $ROS_DOMAIN_ID or 0)")
    p.add_argument("--real-time-factor", type=float, default=0.5,
                   help="the driver's simulated s per wall s (default 0.5: a loaded machine keeps the periods)")
    p.add_argument("--no-lockstep", action="store_true",
                   help="the driver steps on its timer (a real hand's timing; figures then vary with DDS timing) "
                        "and the in-process run takes one period of command latency; default: driver lockstep, "
                        "event-driven controller (repeatable), against eval-learned's own timing")
    p.add_argument("--timeout", type=float, default=600.0, help="wall-clock cap of one trial's graph (s)")
    p.add_argument("--work-dir", default=None, help="folder for per-trial outcomes and logs (default a temporary one)")
    p.add_argument("--json", default=None, help="write the comparison here")
    p.set_defaults(func=_eval_learned_ros)
