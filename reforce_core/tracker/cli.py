"""``reforce train`` (from a recipe file), ``reforce tracker-gain`` and ``reforce runtime-settings``; ``closed-loop-samples`` rolls
trackers out, so it lives with the rollouts in reforce_core.evaluation.cli."""
from __future__ import annotations

from pathlib import Path


def _train(args) -> int:
    from reforce_core.data.storage import open_episode_source
    from reforce_core.tracker.recipe import load_train_recipe
    from reforce_core.tracker.train import train_tracker

    recipe = load_train_recipe(args.config, args.set or ())
    data, out = args.data or recipe.data, args.out or recipe.out
    if not data or not out:
        raise ValueError("name the dataset and the run folder: --data and --out, or data: and out: in the recipe")
    source = open_episode_source(data)
    result = train_tracker(source, Path(out), recipe.train, resume=args.resume, progress=not args.quiet)
    history = result.history
    last = f"val loss {history['val_loss'][-1]:.4e}" if history["val_loss"] else "no epochs run"
    print(f"wrote {result.final_checkpoint} ({last}; initial {history['initial_val_loss']:.4e})")
    return 0


def add_recipe_arguments(parser, example: str) -> None:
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
    add_recipe_arguments(p, "train.seed=1")
    p.add_argument("--data", default=None, nargs="+", metavar="DIR",
                   help="dataset folder (reforce gen-data output), or several of one hand trained on as one "
                        "(default: the recipe's)")
    p.add_argument("--out", default=None, help="run folder (default: the recipe's)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its latest epoch checkpoint")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_train)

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

    r = sub.add_parser("runtime-settings", help="show or set a tracker checkpoint's runtime safety layers",
                       description="Print the runtime settings a checkpoint carries (the force guard and the "
                                   "reference envelope that tracker_node and `reforce eval` run with it), or write "
                                   "them from a YAML file (config/runtime/reforce_default.yaml for the shipped "
                                   "model). The weights are not touched; the file is replaced atomically.")
    r.add_argument("checkpoint", help="tracker checkpoint (.pt)")
    r.add_argument("--config", default=None, metavar="SETTINGS.yaml",
                   help="write these settings (keys force_guard, reference_envelope; null turns one off)")
    r.add_argument("--out", default=None, help="write to this file instead of replacing the checkpoint")
    r.set_defaults(func=_runtime_settings)


def _tracker_gain(args) -> int:
    import json

    from reforce_core.data.storage import DatasetReader, hand_spec_for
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


def _runtime_settings(args) -> int:
    import json

    from reforce_core.tracker.checkpoint import load_checkpoint, save_checkpoint
    from reforce_core.tracker.runtime_settings import load_runtime_settings

    payload = load_checkpoint(args.checkpoint)
    if args.config:
        payload["runtime_settings"] = load_runtime_settings(args.config)
        print(f"wrote {save_checkpoint(args.out or args.checkpoint, payload)}")
    print(json.dumps(payload.get("runtime_settings") or {}, indent=2))
    return 0
