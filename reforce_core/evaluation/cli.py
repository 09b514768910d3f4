"""``reforce closed-loop-samples``, ``eval``, ``tune-admittance``, ``ablation``, ``make-task-demos`` and
``eval-learned``."""
from __future__ import annotations

import argparse
import json
import shlex
import sys
from dataclasses import fields
from pathlib import Path

from reforce_core.parallel import add_parallel_arguments
from reforce_core.tracker.cli import add_recipe_arguments


def _eval(args) -> int:
    from reforce_core.evaluation.evaluate import EvalConfig, evaluate, format_table, format_timing, write_json

    config = EvalConfig(data=args.data, controllers=args.controllers, split=args.split, episodes=args.episodes,
                        suite=args.suite, seed=args.seed, checkpoint=args.checkpoint,
                        admittance_gains=args.admittance_gains, workers=args.workers, backend=args.backend,
                        chunk_size=args.chunk_size, horizon_frames=args.horizon,
                        reference_mode=args.reference_mode, metric_force=args.metric_force,
                        ray_address=args.ray_address,
                        onset_frames=_onset_frames(args.onset_frames) if args.onset_plot or args.onset_frames else None,
                        error_phases=args.error_phases,
                        reforce_force_guard=_force_guard(args.reforce_force_guard),
                        reforce_envelope=_envelope(args.reforce_envelope, args.checkpoint),
                        reference_delay_steps=reference_delays(args.reference_delay, args.controllers))
    results = evaluate(config, progress=not args.quiet)
    results["command"] = "reforce " + shlex.join(sys.argv[1:])
    n = len(results["dataset"]["evaluated_episodes"])
    print(f"suite {config.suite}, split {config.split}, {n} episodes, seed {config.seed}, data {config.data}")
    print(format_table(results))
    print(format_timing(results))
    phases = ", ".join(f"{name} " + "/".join(str(v) for v in s["over_force_by_phase"].values())
                       for name, s in results["controllers"].items() if "over_force_by_phase" in s)
    if phases:
        print(f"over-force episodes by where they first go over (onset/hold/release): {phases}")
    impacts = ", ".join(f"{name} {s['over_force_at_first_touch']} of {s['over_force']}"
                        for name, s in results["controllers"].items() if "over_force_at_first_touch" in s)
    if impacts:
        print(f"over-force episodes that first went over on a finger's first sample in contact: {impacts}")
    if results.get("onset"):
        peaks = ", ".join(f"{k} {v:.3f}" for k, v in results["onset"]["mean_peak_n"].items())
        print(f"contact onset, mean peak force in the window (N): {peaks}")
    if results.get("error_phases"):
        from reforce_core.evaluation.error_phases import format_phase_errors

        print("force error summed by phase of each finger's reference (N x finger-steps):")
        print(format_phase_errors(results["error_phases"]))
    if args.json:
        print(f"wrote {write_json(results, args.json)}")
    if args.onset_plot:
        from reforce_core.evaluation.plots import plot_onset

        print(f"wrote {plot_onset(results['onset'], args.onset_plot)}")
    if args.plots:
        from reforce_core.data.storage import DatasetReader
        from reforce_core.evaluation.plots import write_eval_plots

        for path in write_eval_plots(results, DatasetReader(config.data).hand_spec.finger_names, args.plots):
            print(f"wrote {path}")
    return 0


def _force_guard(text: str) -> str | dict:
    if text in ("checkpoint", "off"):
        return text
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) not in (1, 2):
        raise ValueError(f"--reforce-force-guard takes 'checkpoint', 'off' or MARGIN_N[,BACKOFF_RAD], got {text!r}")
    return {"margin_n": values[0], **({"backoff_rad": values[1]} if len(values) == 2 else {})}


def _envelope(text: str, checkpoint: str | None = None) -> str | dict:
    """--reforce-envelope: 'checkpoint', 'off', KEY=VALUE[,KEY=VALUE...] over ReferenceEnvelopeConfig's
    defaults, or 'checkpoint,KEY=VALUE[,...]': the envelope ``checkpoint`` (default: the shipped model)
    carries, with those fields changed."""
    from reforce_core.tracker.reference_envelope import ReferenceEnvelopeConfig

    if text in ("checkpoint", "off"):
        return text
    usage = ("--reforce-envelope takes 'checkpoint', 'off', KEY=VALUE[,KEY=VALUE...] or "
             f"checkpoint,KEY=VALUE[,...], got {text!r}")
    items, base = text.split(","), {}
    if items[0].strip() == "checkpoint":
        from reforce_core.controllers.registry import default_checkpoint_path
        from reforce_core.tracker.checkpoint import load_checkpoint

        path = checkpoint or default_checkpoint_path()
        base = (load_checkpoint(path).get("runtime_settings") or {}).get("reference_envelope")
        if base is None:
            raise ValueError(f"--reforce-envelope {text!r}: the checkpoint {path} carries no reference envelope "
                             "to change (write one with reforce runtime-settings, or give every field)")
        items = items[1:]
    values = {}
    for item in items:
        key, sep, value = item.partition("=")
        try:
            values[key.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep:
            raise ValueError(usage)
    return ReferenceEnvelopeConfig.from_dict({**base, **values}).to_dict()


def reference_delays(text: str | None, controllers: str | tuple) -> dict[str, int]:
    """--reference-delay: STEPS (every controller) or NAME=STEPS[,NAME=STEPS...] -> {controller: steps}."""
    if not text:
        return {}
    names = [c.strip() for c in controllers.split(",") if c.strip()] if isinstance(controllers, str) else list(controllers)
    usage = f"--reference-delay takes STEPS or NAME=STEPS[,NAME=STEPS...] (control steps), got {text!r}"
    if "=" not in text:
        try:
            return {name: int(text) for name in names}
        except ValueError:
            raise ValueError(usage) from None
    delays = {}
    for item in text.split(","):
        name, _, steps = item.partition("=")
        try:
            delays[name.strip()] = int(steps)
        except ValueError:
            raise ValueError(usage) from None
    return delays


def _onset_frames(text: str | None) -> tuple[int, int]:
    from reforce_core.evaluation.onset import DEFAULT_ONSET_FRAMES

    if not text:
        return DEFAULT_ONSET_FRAMES
    try:
        before, after = (int(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--onset-frames takes BEFORE,AFTER (control steps), got {text!r}") from None
    return before, after


def _tune(args) -> int:
    from reforce_core.evaluation.tuning import TuningConfig, tune_admittance, write_tuning_result

    config = TuningConfig(data=args.data, split=args.split, episodes=args.episodes, suite=args.suite,
                          trials=args.trials, seed=args.seed, workers=args.workers, backend=args.backend,
                          ray_address=args.ray_address,
                          over_force_penalty_n=args.over_force_penalty)
    result = tune_admittance(config, progress=not args.quiet)
    best = result["best"]
    print(f"best of {len(result['trials'])} trials (objective {best['objective']:.4f}, E_F {best['e_f_n']:.4f} N, "
          f"over-force rate {best['over_force_rate']:.3f}) on {result['episodes']} '{config.split}' episodes:")
    print(json.dumps(result["gains"], indent=1))
    print(f"wrote {write_tuning_result(result, args.out)}")
    return 0


def _ablation(args) -> int:
    from reforce_core.evaluation.ablation import AblationConfig, run_ablation

    config = AblationConfig(data=args.data, out_dir=args.out, mixtures=args.mixtures, variants=args.variants,
                            seeds=args.seeds, epochs=args.epochs, steps_per_epoch=args.steps_per_epoch,
                            batch_size=args.batch_size, episodes=args.episodes, split=args.split, suite=args.suite,
                            eval_seed=args.eval_seed, workers=args.workers, backend=args.backend,
                            ray_address=args.ray_address, max_cells=args.max_cells, table_json=args.table_json,
                            eval_data=args.eval_data)
    result = run_ablation(config, progress=not args.quiet)
    print(result["markdown"])
    print(f"cells: {result['cells_reused']} finished before (read from {Path(args.out) / 'cells'}), "
          f"{result['cells_run']} run now, {len(result['cells_pending'])} still to run")
    for point in result["orderings_vs_paper"]:
        where = point.get("mixture") or point.get("variant")
        verdict = {True: "holds", False: "does NOT hold", None: "not decided yet (cells missing)"}[point["holds"]]
        print(f"paper: {point['claim']} ({where}): {verdict}")
    print(f"wrote {Path(args.out) / 'ablation.md'} and {Path(args.out) / 'ablation.json'}"
          + (f" and {args.table_json}" if args.table_json else ""))
    return 0


def _shift_suite(args) -> int:
    from reforce_core.evaluation.shift import (
        ShiftSuiteConfig,
        format_shift_table,
        run_shift_suite,
        wide_shift_configs,
        write_shift_result,
    )

    if args.wide and args.configs:
        raise SystemExit("reforce shift-suite: give --wide or --configs, not both")
    configs = wide_shift_configs() if args.wide else (args.configs or ())
    config = ShiftSuiteConfig(out_dir=args.out, configs=configs, episodes=args.episodes, seed=args.seed,
                              controllers=args.controllers, checkpoint=args.checkpoint,
                              admittance_gains=args.admittance_gains, suite=args.suite, eval_seed=args.eval_seed,
                              workers=args.workers, backend=args.backend, ray_address=args.ray_address,
                              reforce_envelope=_envelope(args.reforce_envelope, args.checkpoint),
                              reference_delay_steps=reference_delays(args.reference_delay, args.controllers))
    result = run_shift_suite(config, progress=not args.quiet)
    print(format_shift_table(result))
    if "reforce" in config.controllers:
        from reforce_core.evaluation.quality_goal import check_results, format_markdown

        print("\nIssue 17's quality goal on each set (reforce goal-check; replay and admittance are its baselines):")
        print(format_markdown([("shift", name, checked) for name, checked in check_results(result).items()]))
    if args.json:
        print(f"wrote {write_shift_result(result, args.json)}")
    return 0


def register(sub) -> None:
    from reforce_core.tracker.reference_envelope import ReferenceEnvelopeConfig

    c = sub.add_parser("closed-loop-samples", help="DAgger: roll a tracker out on training episodes and label "
                                                   "its states with the demonstrator",
                       description="Roll the checkpoint out in closed loop on training-split episodes under a "
                                   "perturbation suite, re-create each episode's force-regulated demonstrator "
                                   "and label every visited state with its command increment. Writes an .npz "
                                   "for a training recipe's train.closed_loop_samples. The label timing comes "
                                   "from the checkpoint. Never reads val or test.")
    add_recipe_arguments(c, "closed_loop.episodes=100")
    c.add_argument("--data", default=None, help="dataset folder (force-regulated demonstrations; default: the "
                                                "recipe's)")
    c.add_argument("--checkpoint", default=None, help="tracker checkpoint to roll out (default: the recipe's)")
    c.add_argument("--out", default=None, help="output .npz (default: the recipe's)")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    add_parallel_arguments(c)
    c.set_defaults(func=_closed_loop_samples)

    from reforce_core.controllers.admittance import default_gains_path
    from reforce_core.controllers.registry import CONTROLLER_NAMES
    from reforce_core.evaluation.ablation import MIXTURES
    from reforce_core.evaluation.scenarios import DEFAULT_HORIZON_FRAMES, REFERENCE_MODES, SUITES
    from reforce_core.tracker.config import PAPER_INPUT_VARIANTS

    p = sub.add_parser("eval", help="closed-loop force-tracking evaluation in simulation",
                       description="Re-simulate held-out episodes under a perturbation suite and compare "
                                   "controllers with the paper's metrics (E_F, force-safe success, over-force, "
                                   "severe missing contact, active fingers).")
    p.add_argument("--data", required=True, help="dataset folder")
    p.add_argument("--controllers", default=",".join(CONTROLLER_NAMES),
                   help=f"comma-separated, from {', '.join(CONTROLLER_NAMES)} (default all)")
    p.add_argument("--split", default="test", help="split to evaluate on (default test)")
    p.add_argument("--episodes", type=int, default=20, help="episodes (a seeded draw from the split; default 20)")
    p.add_argument("--suite", default="default", help=f"perturbation suite: {', '.join(SUITES)} (default default)")
    p.add_argument("--seed", type=int, default=0, help="seed of the episode draw and perturbations (default 0)")
    p.add_argument("--checkpoint", default=None, help="ReForce checkpoint (default models/reforce_default.pt)")
    p.add_argument("--admittance-gains", default=None, help=f"admittance gains JSON (default {default_gains_path()})")
    p.add_argument("--chunk-size", type=int, default=32, help="episodes stepped in lockstep per worker task (default 32): larger chunks share each batched controller call among more episodes")
    p.add_argument("--horizon", type=int, default=DEFAULT_HORIZON_FRAMES,
                   help=f"future-window frames of the reference (default {DEFAULT_HORIZON_FRAMES}, as in training)")
    p.add_argument("--reference-mode", default="future_mean", choices=list(REFERENCE_MODES),
                   help="future_mean (as trained, the default) or instant (q*_t = demo q_cmd_t, F*_t = demo F_t)")
    p.add_argument("--metric-force", default="true", choices=["true", "measured"],
                   help="forces of E_F: contact solver (default) or sensor readings")
    p.add_argument("--json", default=None, help="write the results here")
    p.add_argument("--reforce-force-guard", default="checkpoint",
                   help="ReForce's runtime force guard: 'checkpoint' (default: the checkpoint's runtime setting, "
                        "as tracker_node runs it), 'off', or MARGIN_N[,BACKOFF_RAD] to try one")
    p.add_argument("--reforce-envelope", default="checkpoint",
                   help="ReForce's reference envelope (how fast its command may leave q*; tracker/reference_envelope"
                        ".py): 'checkpoint' (default: the checkpoint's runtime setting, as tracker_node runs it), "
                        "'off', KEY=VALUE[,...] to try one (the fields not given keep the dataclass defaults), or "
                        "checkpoint,KEY=VALUE[,...]: the checkpoint's envelope with those fields changed, e.g. "
                        "checkpoint,lead_rate_rad=0.007; the keys are ReferenceEnvelopeConfig's fields ("
                        f"{', '.join(f.name for f in fields(ReferenceEnvelopeConfig))})")
    p.add_argument("--onset-plot", default=None,
                   help="write the contact-onset figure here (force vs time around each finger's first "
                        "contact in the demonstration, averaged over the episodes; JSON key 'onset')")
    p.add_argument("--reference-delay", default=None,
                   help="STEPS or NAME=STEPS[,NAME=STEPS...]: that controller (every one for a bare STEPS) acts on "
                        "the reference it was given that many control steps before; the metric's reference is not "
                        "delayed. The default reference (the paper's mean over the next 16 frames) runs about 8 "
                        "steps ahead of the demonstration's force, so this shows how much each controller's E_F "
                        "owes to the reference's timing (e.g. admittance=8,reforce=4)")
    p.add_argument("--error-phases", action="store_true",
                   help="also sum each controller's force error by phase of each finger's reference (no contact, "
                        "before, onset, hold, release, after; with excess and deficit) and print it (JSON key "
                        "'error_phases')")
    p.add_argument("--onset-frames", default=None,
                   help="BEFORE,AFTER control steps of the onset window (default 20,60)")
    p.add_argument("--plots", default=None, help="write figures into this folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_parallel_arguments(p)
    p.set_defaults(func=_eval)

    t = sub.add_parser("tune-admittance", help="random search of the admittance baseline's gains (val split)",
                       description="Random search over k_p, k_d, M, B, K, lambda on validation episodes "
                                   "(never test); writes the best gains as JSON.")
    t.add_argument("--data", required=True, help="dataset folder")
    t.add_argument("--split", default="val", help="val (default) or train; test is refused")
    t.add_argument("--episodes", type=int, default=12, help="validation episodes per trial (default 12)")
    t.add_argument("--suite", default="default", help=f"perturbation suite (default default): {', '.join(SUITES)}")
    t.add_argument("--trials", type=int, default=24, help="random trials besides the defaults (default 24)")
    t.add_argument("--seed", type=int, default=0, help="seed of the search and the scenarios (default 0)")
    t.add_argument("--over-force-penalty", type=float, default=0.5,
                   help="objective = E_F + this (N) x over-force rate (default 0.5)")
    t.add_argument("--out", default=str(default_gains_path()), help=f"gains JSON (default {default_gains_path()})")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    add_parallel_arguments(t)
    t.set_defaults(func=_tune)

    a = sub.add_parser("ablation", help="training mixture x input variant x seed ablation (paper Table 3)",
                       description="Train the tracker for each mixture, input variant and seed, evaluate each on "
                                   "one held-out set and write a markdown table of mean ± sample std.")
    a.add_argument("--data", required=True, help="dataset folder (train/val for training, --split for evaluation)")
    a.add_argument("--out", required=True, help="folder for the runs, ablation.md and ablation.json")
    a.add_argument("--mixtures", default=",".join(MIXTURES), help=f"comma-separated from {', '.join(MIXTURES)}")
    a.add_argument("--variants", default=",".join(PAPER_INPUT_VARIANTS),
                   help=f"comma-separated from {', '.join(PAPER_INPUT_VARIANTS)}")
    a.add_argument("--seeds", default="0,1,2", help="training seeds (default 0,1,2)")
    a.add_argument("--epochs", type=int, default=20)
    a.add_argument("--steps-per-epoch", type=int, default=500)
    a.add_argument("--batch-size", type=int, default=1024)
    a.add_argument("--episodes", type=int, default=20, help="evaluation episodes (default 20)")
    a.add_argument("--split", default="test", help="evaluation split (default test)")
    a.add_argument("--suite", default="nominal", help="evaluation suite (default nominal, as the paper's ablation)")
    a.add_argument("--eval-seed", type=int, default=0)
    a.add_argument("--eval-data", default=None,
                   help="held-out dataset evaluated on (default --data; e.g. data/heldout_v3 with --split test)")
    a.add_argument("--max-cells", type=int, default=None,
                   help="run at most this many unfinished cells now (finished cells in OUT/cells are always "
                        "reused; run again to continue the grid)")
    a.add_argument("--table-json", default=None,
                   help="also write the per-cell table here, e.g. docs/results/ablation_table3.json")
    a.add_argument("--quiet", action="store_true", help="no progress bar")
    add_parallel_arguments(a)
    a.set_defaults(func=_ablation)

    from reforce_core.evaluation.shift import SHIFT_SEED

    h = sub.add_parser("shift-suite", help="generate the shift suite's held-out sets and evaluate every controller",
                       description="For each generator config (default config/datasets/shift_*.yaml: settings "
                                   "outside the training ranges, one axis at a time and combined), generate a "
                                   "test-only set under OUT/<name> (resumable) and evaluate the controllers on all "
                                   "of it. Nothing is trained or tuned on these sets.")
    h.add_argument("--out", required=True, help="folder for the generated sets (one sub-folder per config)")
    h.add_argument("--configs", nargs="*", default=None, help="generator configs (default the shipped shift_*.yaml)")
    h.add_argument("--wide", action="store_true",
                   help="the wider suite, config/datasets/shift_wide/shift_*.yaml: contact timing and placement further "
                        "out, and the other side of training on every other axis")
    h.add_argument("--episodes", type=int, default=200, help="episodes per set (default 200)")
    h.add_argument("--seed", type=int, default=SHIFT_SEED, help=f"base seed of the sets (default {SHIFT_SEED})")
    h.add_argument("--controllers", default=",".join(CONTROLLER_NAMES), help="comma-separated (default all)")
    h.add_argument("--checkpoint", default=None, help="ReForce checkpoint (default models/reforce_default.pt)")
    h.add_argument("--admittance-gains", default=None, help=f"admittance gains JSON (default {default_gains_path()})")
    h.add_argument("--suite", default="default", help="perturbation suite (default default)")
    h.add_argument("--eval-seed", type=int, default=0)
    h.add_argument("--reforce-envelope", default="checkpoint",
                   help="ReForce's reference envelope, as reforce eval's flag: 'checkpoint' (default), 'off', "
                        "KEY=VALUE[,...] or checkpoint,KEY=VALUE[,...] (the checkpoint's with those fields changed)")
    h.add_argument("--reference-delay", default=None,
                   help="STEPS or NAME=STEPS[,...]: as reforce eval's flag, that controller acts on the reference of "
                        "that many control steps before (the metric's reference is not delayed)")
    h.add_argument("--json", default=None, help="write the results here (e.g. docs/results/shift_suite.json)")
    add_parallel_arguments(h)
    h.add_argument("--quiet", action="store_true")
    h.set_defaults(func=_shift_suite)

    g = sub.add_parser("goal-check", help="check issue 17's quality goal, every criterion, on eval / shift-suite JSON",
                       description="Reads `reforce eval` and `reforce shift-suite` results (.json or .json.gz) and "
                                   "prints, per set, every criterion of the quality goal (E_F <= 0.80 x admittance "
                                   "and <= 0.6 x replay; successes and held objects at least admittance's; "
                                   "over-force and severe missing contact at most admittance's). A criterion whose "
                                   "baseline was not run is 'not measured' and does not count as met.")
    g.add_argument("results", nargs="+", help="results files")
    g.add_argument("--fail-unmet", action="store_true", help="exit with status 1 when any set misses the goal")
    g.set_defaults(func=_goal_check)
    register_learned(sub)


def _goal_check(args) -> int:
    from reforce_core.evaluation.quality_goal import check_results, format_markdown, load_result, set_meets_goal

    rows = []
    for path in args.results:
        name = Path(path).name.removesuffix(".gz").removesuffix(".json")
        for set_name, checked in check_results(load_result(path)).items():
            rows.append((name, set_name, checked))
    print(format_markdown(rows))
    return 1 if args.fail_unmet and not all(set_meets_goal(checked) for _, _, checked in rows) else 0


# ------------------------------------------------- learned-reference tasks (paper Table 2)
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


# eval-learned's cap and approach flags (argparse dests) -> LearnedEvalConfig fields.
LEARNED_CAP_FLAGS = {
    "force_cap": "force_cap_n", "cap_hold_fraction": "cap_hold_fraction",
    "cap_from_observed": "cap_backoff_from_observed", "cap_max_lag": "cap_backoff_max_lag_rad",
    "cap_backoff": "cap_backoff_rad",
    "cap_backoff_gain": "cap_backoff_gain_rad_per_n", "cap_lookahead": "cap_lookahead_steps",
    "cap_lookahead_from": "cap_lookahead_from_n",
    "cap_max_lead": "cap_max_lead_rad", "cap_lead_above": "cap_lead_above_n",
    "cap_contact_step": "cap_contact_step_rad", "cap_lead_hold": "cap_lead_hold_s",
    "cap_lead_whole_hand": "cap_lead_whole_hand", "cap_anti_windup": "cap_anti_windup",
    "cap_stall_lead": "cap_stall_lead_rad", "cap_stall_speed": "cap_stall_speed_rad",
    "cap_stall_below": "cap_stall_below_n", "cap_stall_ref_below": "cap_stall_ref_below_n",
    "approach_rate": "approach_rate_rad", "approach_force": "approach_force_n",
    "approach_preview": "approach_preview_steps", "approach_closure": "approach_contact_closure_rad",
}


def learned_cap_settings(args) -> dict:
    """LearnedEvalConfig's force-cap and slow-approach fields from parsed ``eval-learned`` arguments: the
    ``--cap-preset`` file's settings (none without one), then every cap or approach flag given on the command
    line over them; a setting neither sets keeps LearnedEvalConfig's default (LiveLoopConfig's). The cap flags
    follow the controller nodes' conventions (``reforce_core.force_cap_presets``): 0 switches a limit off, a
    negative ``--cap-lead-above`` gates every finger, so a flag can undo a preset's setting."""
    from reforce_core.force_cap_presets import CAP_PARAMETERS, live_loop_cap_settings, load_force_cap_preset
    from reforce_core.hand import load_hand_spec

    spec = load_hand_spec()
    settings: dict = {}
    if getattr(args, "cap_preset", None):
        preset = load_force_cap_preset(args.cap_preset, spec.n_fingers, tuple(spec.finger_names))
        settings.update(preset.cap)
        settings.update(preset.approach)
    given = {name: getattr(args, flag) for flag, name in LEARNED_CAP_FLAGS.items() if hasattr(args, flag)}
    cap_flags = {name: value for name, value in given.items() if name in CAP_PARAMETERS}
    settings.update({name: value for name, value in given.items() if name not in CAP_PARAMETERS})
    settings.update(live_loop_cap_settings(cap_flags, spec.n_fingers, tuple(spec.finger_names)))
    return settings


def learned_config_from_args(args):
    """The LearnedEvalConfig of parsed ``eval-learned`` arguments (also used by scripts/diagnose_force_cap.py)."""
    from reforce_core.evaluation.learned import LearnedEvalConfig

    return LearnedEvalConfig(task=args.task, trials=args.trials, compositions=tuple(args.compositions),
                             seed=args.seed, suite=args.suite, **learned_cap_settings(args),
                             history_source=args.history_source, query_rate_hz=args.query_rate,
                             recency=args.recency, support_release_steps=args.support_release_steps,
                             act_checkpoint=args.act_checkpoint,
                             reforce_checkpoint=args.checkpoint, workers=args.workers,
                             backend=args.backend, ray_address=args.ray_address)


def _eval_learned(args) -> int:
    from reforce_core.evaluation.learned import evaluate_learned, format_table, write_json

    config = learned_config_from_args(args)
    results = evaluate_learned(config, progress=not args.quiet)
    results["command"] = "reforce " + shlex.join(sys.argv[1:])
    cap = config.live_loop_config.describe_cap()
    print(f"task {config.task} (threshold {results['force_threshold_n']:g} N), {config.trials} trials per "
          f"composition, suite {config.suite}, seed {config.seed}, force cap {cap}, history {config.history_source}, "
          f"ACT {config.act_checkpoint_path}")
    print(format_table(results))
    missed = {name: row["missed_query_deadlines"] for name, row in results["compositions"].items()}
    print(f"missed ACT query deadlines: {missed}")
    if args.json:
        print(f"wrote {write_json(results, args.json)}")
    return 0


def register_learned(sub) -> None:
    """make-task-demos and eval-learned: the learned-reference tasks (paper Table 2)."""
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

    from reforce_core.act.approach import ApproachLimitConfig
    from reforce_core.act.ensembling import DEFAULT_RECENCY
    from reforce_core.act.runtime import DEFAULT_QUERY_RATE_HZ, HISTORY_SOURCES
    from reforce_core.evaluation.learned import COMPOSITIONS, DEFAULT_SUPPORT_RELEASE_STEPS
    from reforce_core.evaluation.scenarios import SUITES

    p = sub.add_parser("eval-learned", help="Table 2: the ACT reference policy alone, + admittance, + ReForce",
                       description="Closed-loop MuJoCo evaluation with the task's ACT policy as the source of "
                                   "(q*, F*): replayed alone, through the admittance controller, and through "
                                   "ReForce, on held-out task worlds under the default suite's perturbations. "
                                   "Prints the paper's Table 2 layout with 95 %% intervals.")
    p.add_argument("--task", choices=TASK_NAMES, required=True)
    p.add_argument("--trials", type=int, default=20, help="trials per composition (default 20)")
    p.add_argument("--compositions", nargs="+", choices=tuple(COMPOSITIONS), default=list(COMPOSITIONS))
    p.add_argument("--cap-preset", default=None, metavar="TASK|FILE",
                   help="the force cap and slow approach chosen for a task, from config/force_cap/<TASK>.yaml or a "
                        "preset file (reforce_core.force_cap_presets; the same file the controller nodes and act_node "
                        "load with --params-file); the cap and approach flags below override single settings")
    p.add_argument("--force-cap", type=float, default=argparse.SUPPRESS,
                   help="per-finger force cap (N) of the live loop for every composition (default none)")
    p.add_argument("--cap-hold-fraction", type=float, default=argparse.SUPPRESS,
                   help="with --force-cap: above this fraction of the cap a finger may not close further "
                        "(default 1.0: no hold band, the live loop's back-off alone)")
    p.add_argument("--cap-from-observed", action=argparse.BooleanOptionalAction, default=argparse.SUPPRESS,
                   help="with --force-cap: back a capped finger off from its observed joints when they lag the "
                        "command (default: from the last command)")
    p.add_argument("--cap-max-lag", type=float, default=argparse.SUPPRESS,
                   help="with --force-cap: a finger over its cap has no flexion command more than this below its "
                        "observed joint (rad; default none, 0: none: the back-off goes as deep as it runs)")
    p.add_argument("--cap-backoff", type=float, default=argparse.SUPPRESS,
                   help="with --force-cap: flexion back-off per tick of a finger over its cap (rad, default 0.01)")
    p.add_argument("--cap-backoff-gain", type=float, default=argparse.SUPPRESS,
                   help="with --force-cap: extra back-off per tick per Newton of predicted force over the cap "
                        "(rad/N, default 0)")
    p.add_argument("--cap-lookahead", type=float, default=argparse.SUPPRESS,
                   help="with --force-cap: act on the force predicted this many ticks ahead from its rise since "
                        "the last tick (ticks, default 0: the measured force)")
    p.add_argument("--cap-lookahead-from", type=float, default=argparse.SUPPRESS,
                   help="with --cap-lookahead: count the rise only of a finger whose last reading was above this, "
                        "one already in contact (N; default, or 0: every rise)")
    p.add_argument("--cap-max-lead", type=float, default=argparse.SUPPRESS,
                   help="with --force-cap: no flexion command may lead its observed joint by more than this (rad, "
                        "default no limit, 0: none); bounds the servo's push and the impact of a fast-closing finger")
    p.add_argument("--cap-lead-above", type=float, default=argparse.SUPPRESS,
                   help="with --cap-max-lead: limit the lead only of fingers whose measured force or force "
                        "reference is above this (N; default, or negative: every finger always)")
    p.add_argument("--cap-contact-step", type=float, default=argparse.SUPPRESS,
                   help="with --force-cap: the largest closing step per tick of a finger under the lead gate (rad, "
                        "default, or 0: the step bound)")
    p.add_argument("--cap-lead-hold", type=float, default=argparse.SUPPRESS,
                   help="with --cap-lead-above: a finger stays gated this long after its force last exceeded it "
                        "(s, default 0)")
    p.add_argument("--cap-lead-whole-hand", action=argparse.BooleanOptionalAction, default=argparse.SUPPRESS,
                   help="with --cap-lead-above: one finger in contact gates every finger")
    p.add_argument("--cap-anti-windup", action=argparse.BooleanOptionalAction, default=argparse.SUPPRESS,
                   help="with --force-cap: the controller continues from the command the cap let through, not "
                        "from its own (a tracker's accumulated command otherwise runs on behind the cap)")
    p.add_argument("--cap-stall-lead", type=float, default=argparse.SUPPRESS,
                   help="with --force-cap: a stalled finger (flexion joints still, fingertip and F* low: blocked "
                        "by a link, not the pad) may lead its observed joints by at most this (rad; default, or 0: off)")
    p.add_argument("--cap-stall-speed", type=float, default=argparse.SUPPRESS,
                   help="with --cap-stall-lead: a finger whose flexion joints moved at most this since the last "
                        "tick is still (rad per tick, default 0.005)")
    p.add_argument("--cap-stall-below", type=float, default=argparse.SUPPRESS,
                   help="with --cap-stall-lead: ... and whose fingertip reads under this (N, default 0.1)")
    p.add_argument("--cap-stall-ref-below", type=float, default=argparse.SUPPRESS,
                   help="with --cap-stall-lead: ... and whose F* is under this (N; default, or 0: any F*)")
    p.add_argument("--suite", choices=SUITES, default="default", help="perturbation suite (default: default)")
    p.add_argument("--seed", type=int, default=0, help="seed of the worlds and perturbations (default 0)")
    p.add_argument("--history-source", choices=HISTORY_SOURCES, default="commanded",
                   help="what the ACT history is built from (default commanded)")
    p.add_argument("--query-rate", type=float, default=DEFAULT_QUERY_RATE_HZ,
                   help=f"ACT queries per second (Hz, default {DEFAULT_QUERY_RATE_HZ:g})")
    p.add_argument("--recency", type=float, default=DEFAULT_RECENCY,
                   help=f"temporal-ensembling recency m: weight exp(-m * age) (default {DEFAULT_RECENCY:g}; "
                        "negative weighs the oldest most, like LeRobot)")
    approach = ApproachLimitConfig()
    p.add_argument("--approach-rate", type=float, default=argparse.SUPPRESS,
                   help="slow approach: the fastest q*'s flexion joints of a finger that expects contact may close "
                        "(rad per control step, default 0 = off); it shapes the reference of every composition")
    p.add_argument("--approach-force", type=float, default=argparse.SUPPRESS,
                   help="with --approach-rate: the F* forecast at which a finger expects contact "
                        f"(N, default {approach.expect_force_n:g})")
    p.add_argument("--approach-preview", type=int, default=argparse.SUPPRESS,
                   help="with --approach-rate: control steps the F* forecast looks ahead "
                        f"(default {approach.preview_steps})")
    p.add_argument("--approach-closure", type=float, nargs="+", default=argparse.SUPPRESS, metavar="RAD",
                   help="with --approach-rate: per finger (the hand's order, thumb first), the closure (sum of its "
                        "flexion joints, rad, in the commanded joints) at which it expects contact whatever its F* "
                        "forecast; 0: the forecast alone (default: none)")
    p.add_argument("--support-release-steps", type=int, default=DEFAULT_SUPPORT_RELEASE_STEPS,
                   help="soften the task's support (the weld standing in for the table) over this many control "
                        f"steps at the hold's start before switching it off (default {DEFAULT_SUPPORT_RELEASE_STEPS}, "
                        "since session 29; 0: off at once, as every figure before it)")
    p.add_argument("--act-checkpoint", default=None, help="ACT checkpoint (default models/act_<task>.pt)")
    p.add_argument("--checkpoint", default=None, help="ReForce tracker checkpoint (default the shipped one)")
    p.add_argument("--json", default=None, help="write the results here")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_parallel_arguments(p)
    p.set_defaults(func=_eval_learned)


def _closed_loop_samples(args) -> int:
    from reforce_core.evaluation.closed_loop_samples import generate_closed_loop_samples, load_closed_loop_recipe
    from reforce_core.parallel import parallel_config_from_args

    config, out = load_closed_loop_recipe(args.config, args.set or (), data=args.data, checkpoint=args.checkpoint,
                                          out=args.out, parallel=parallel_config_from_args(args))
    summary = generate_closed_loop_samples(config, out, progress=not args.quiet)
    skipped = (f" ({summary['skipped_dropped_demos']} demonstrations that dropped their object skipped)"
               if summary["held_demos_only"] else "")
    print(f"wrote {out}: {summary['samples']} samples from {summary['episodes_kept']} of "
          f"{summary['episodes_requested']} rollouts{skipped}")
    return 0
