"""``reforce train``, ``reforce closed-loop-samples`` (both from recipe files) and ``reforce tracker-gain``."""
from __future__ import annotations

from pathlib import Path

from reforce_core.parallel import add_parallel_arguments


def _train(args) -> int:
    from reforce_core.data.storage import DatasetReader
    from reforce_core.tracker.recipe import load_train_recipe
    from reforce_core.tracker.train import train_tracker

    recipe = load_train_recipe(args.config, args.set or ())
    data, out = args.data or recipe.data, args.out or recipe.out
    if not data or not out:
        raise ValueError("name the dataset and the run folder: --data and --out, or data: and out: in the recipe")
    reader = DatasetReader(data)
    result = train_tracker(reader, Path(out), recipe.train, resume=args.resume, progress=not args.quiet)
    history = result.history
    last = f"val loss {history['val_loss'][-1]:.4e}" if history["val_loss"] else "no epochs run"
    print(f"wrote {result.final_checkpoint} ({last}; initial {history['initial_val_loss']:.4e})")
    return 0


def _add_recipe_arguments(parser, example: str) -> None:
    parser.add_argument("--config", default=None, metavar="RECIPE.yaml",
                        help="recipe file (YAML; see config/recipes/); without it, the defaults")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help=f"override one recipe value by its dotted key, e.g. --set {example} (the value is "
                             "read as YAML; repeat for more)")


def register(sub) -> None:
    p = sub.add_parser("train", help="train the ReForce force tracker on a dataset",
                       description="Behaviour-cloning training of the ReForce tracker from a recipe file "
                                   "(config/recipes/; without one, the paper's defaults: AdamW lr 1e-3, wd 1e-5, "
                                   "batch 1024, 20 epochs x 500 steps, mixture 70/20/10). Writes "
                                   "RUN/checkpoints/epoch_NNN.pt each epoch, RUN/history.json, RUN/loss.png and "
                                   "the final RUN/tracker.pt.")
    _add_recipe_arguments(p, "train.seed=1")
    p.add_argument("--data", default=None, help="dataset folder (reforce gen-data output; default: the recipe's)")
    p.add_argument("--out", default=None, help="run folder (default: the recipe's)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its latest epoch checkpoint")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_train)

    c = sub.add_parser("closed-loop-samples", help="DAgger: roll a tracker out on training episodes and label "
                                                   "its states with the demonstrator",
                       description="Roll the checkpoint out in closed loop on training-split episodes under a "
                                   "perturbation suite, re-create each episode's force-regulated demonstrator "
                                   "and label every visited state with its command increment. Writes an .npz "
                                   "for a training recipe's train.closed_loop_samples. The label timing comes "
                                   "from the checkpoint. Never reads val or test.")
    _add_recipe_arguments(c, "closed_loop.episodes=100")
    c.add_argument("--data", default=None, help="dataset folder (force-regulated demonstrations; default: the "
                                                "recipe's)")
    c.add_argument("--checkpoint", default=None, help="tracker checkpoint to roll out (default: the recipe's)")
    c.add_argument("--out", default=None, help="output .npz (default: the recipe's)")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    add_parallel_arguments(c)
    c.set_defaults(func=_closed_loop_samples)

    g = sub.add_parser("tracker-gain", help="the tracker's implied force gain next to the demonstrator's",
                       description="Raise one finger's measured force by 0.1 N on clean samples where that finger "
                                   "is in force regulation and report how much the policy's flexion update "
                                   "drops per newton, beside the force-regulated demonstrator's gain.")
    g.add_argument("--data", required=True, help="dataset folder (force-regulated demonstrations)")
    g.add_argument("--checkpoint", required=True, help="tracker checkpoint")
    g.add_argument("--split", default="val", choices=["train", "val", "test"], help="split (default val)")
    g.add_argument("--episodes", type=int, default=60, help="episodes of the split, in stored order (default 60)")
    g.add_argument("--json", default=None, help="also write the report as JSON")
    g.set_defaults(func=_tracker_gain)


def _tracker_gain(args) -> int:
    import json

    from reforce_core.data.storage import DatasetReader
    from reforce_core.evaluation.evaluate import hand_spec_for
    from reforce_core.tracker.diagnostics import force_gain_report, format_gain_report
    from reforce_core.tracker.runtime import ReForceTracker

    reader = DatasetReader(args.data)
    tracker = ReForceTracker.from_checkpoint(args.checkpoint, hand_spec=hand_spec_for(reader))
    report = force_gain_report(reader, tracker, split=args.split, episodes=args.episodes)
    print(format_gain_report(report))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=2)
    return 0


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
