"""``reforce train``: train the ReForce tracker on a dataset folder."""
from __future__ import annotations

from pathlib import Path

from reforce_core.parallel import add_parallel_arguments


def parse_mixture(text: str) -> tuple[float, float, float]:
    """"0.7,0.2,0.1" -> fractions of (Base, reference-stall, pose-drift) samples."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--mixture must be three numbers base,stall,drift (e.g. 0.7,0.2,0.1), got {text!r}") from None
    if len(values) != 3:
        raise ValueError(f"--mixture must be three numbers base,stall,drift (e.g. 0.7,0.2,0.1), got {text!r}")
    return values


def _train(args) -> int:
    from reforce_core.data.storage import DatasetReader
    from reforce_core.tracker.config import PolicyConfig, SampleConfig, TrainConfig
    from reforce_core.tracker.train import train_tracker

    defaults = TrainConfig()
    samples = SampleConfig(mixture=parse_mixture(args.mixture) if args.mixture else SampleConfig().mixture,
                           label_joints=args.label_joints, stall_offset_max_rad=args.stall_offset,
                           force_dropout_prob=(args.force_dropout if args.force_dropout is not None
                                               else SampleConfig().force_dropout_prob),
                           force_noise_std_n=(args.force_noise if args.force_noise is not None
                                              else SampleConfig().force_noise_std_n),
                           force_response_labels=args.force_response_labels,
                           held_demos_only=args.held_demos_only, force_offset_prob=args.force_offset_prob, force_offset_max_n=args.force_offset_max,
                           joint_noise_std_rad=(args.joint_noise if args.joint_noise is not None
                                                else SampleConfig().joint_noise_std_rad),
                           reference_history_frames=args.reference_history_frames,
                           reference_lead_frames=args.reference_lead_frames,
                           label_timing=args.label_timing)
    config = TrainConfig(
        epochs=args.epochs if args.epochs is not None else defaults.epochs,
        steps_per_epoch=args.steps_per_epoch if args.steps_per_epoch is not None else defaults.steps_per_epoch,
        batch_size=args.batch_size if args.batch_size is not None else defaults.batch_size,
        seed=args.seed,
        lr_schedule=args.lr_schedule,
        closed_loop_samples=tuple(args.closed_loop_samples or ()),
        closed_loop_fraction=args.closed_loop_fraction,
        shuffle_buffer_samples=args.shuffle_buffer or defaults.shuffle_buffer_samples,
        samples=samples,
        policy=PolicyConfig(input_variant=args.input_variant),
    )
    reader = DatasetReader(args.data)
    result = train_tracker(reader, Path(args.out), config, resume=args.resume, progress=not args.quiet)
    history = result.history
    last = f"val loss {history['val_loss'][-1]:.4e}" if history["val_loss"] else "no epochs run"
    print(f"wrote {result.final_checkpoint} ({last}; initial {history['initial_val_loss']:.4e})")
    return 0


def register(sub) -> None:
    from reforce_core.data.generator import MAX_REGULATION_STEP_RAD
    from reforce_core.tracker.closed_loop import EXPERT_FORCE_TARGETS
    from reforce_core.tracker.config import (DEFAULT_INPUT_VARIANT, DEFAULT_REFERENCE_HISTORY_FRAMES, INPUT_VARIANTS,
                                             LABEL_JOINT_SOURCES, LABEL_TIMINGS, LR_SCHEDULES, PolicyConfig)

    p = sub.add_parser("train", help="train the ReForce force tracker on a dataset",
                       description="Behaviour-cloning training of the ReForce tracker (paper defaults: AdamW "
                                   "lr 1e-3, wd 1e-5, batch 1024, 20 epochs x 500 steps, mixture 70/20/10). "
                                   "Writes RUN/checkpoints/epoch_NNN.pt each epoch, RUN/history.json, "
                                   "RUN/loss.png and the final RUN/tracker.pt.")
    p.add_argument("--data", required=True, help="dataset folder (reforce gen-data output)")
    p.add_argument("--out", required=True, help="run folder")
    p.add_argument("--epochs", type=int, default=None, help="epochs (default 20)")
    p.add_argument("--steps-per-epoch", type=int, default=None, help="optimizer steps per epoch (default 500)")
    p.add_argument("--batch-size", type=int, default=None, help="samples per step (default 1024)")
    p.add_argument("--seed", type=int, default=0, help="seed of weights, sampling and augmentation (default 0)")
    p.add_argument("--mixture", default=None, help="fractions base,stall,drift (default 0.7,0.2,0.1)")
    p.add_argument("--input-variant", default=DEFAULT_INPUT_VARIANT, choices=list(INPUT_VARIANTS),
                   help=f"policy inputs (default {DEFAULT_INPUT_VARIANT})")
    p.add_argument("--reference-history-frames", type=int, default=DEFAULT_REFERENCE_HISTORY_FRAMES,
                   help="control steps d back of the reference-change inputs q*_t - q*_{t-d}, F*_t - F*_{t-d} "
                        f"(input variant error_features_history; default {DEFAULT_REFERENCE_HISTORY_FRAMES})")
    p.add_argument("--reference-lead-frames", type=float, default=0.0,
                   help="L (control steps): the policy sees the reference taken back L steps along its slope over "
                        "the last --reference-history-frames, r - L(r - r_{t-d})/d, in training and at run time; "
                        "8.5 undoes the lead of the 16-frame future mean (default 0 = the reference as given, the "
                        "paper's; not with the reference-change variants)")
    p.add_argument("--label-joints", default="commanded", choices=list(LABEL_JOINT_SOURCES),
                   help="joint array of targets and action labels (default commanded = q_cmd)")
    p.add_argument("--label-timing", default="next_command", choices=list(LABEL_TIMINGS),
                   help="next_command (the paper's dq_t = q_{t+1} - q_t) or response (dq_t = q_t - q_{t-1}: the "
                        "demonstrator's answer to state t's own reading, as the runtime applies it; not in the "
                        "paper) (default next_command)")
    p.add_argument("--shuffle-buffer", type=int, default=None, help="shuffle buffer capacity in samples (default 65536)")
    p.add_argument("--stall-offset", type=float, default=0.0,
                   help="rad: stalled references are also shifted per finger by up to this (default 0, the paper's "
                        "pure stall)")
    p.add_argument("--force-dropout", type=float, default=None,
                   help="per-finger probability that a training sample's measured force reads 0 N (default 0.3, "
                        "the paper's)")
    p.add_argument("--force-noise", type=float, default=None,
                   help="N: std of the Gaussian noise added to training samples' measured forces (default 0.1, "
                        "the paper's)")
    p.add_argument("--joint-noise", type=float, default=None,
                   help="rad: std of the Gaussian noise added to training samples' observed joints (default 0.01)")
    p.add_argument("--force-response-labels", action="store_true",
                   help="force-noise augmentation also moves the labels the way the force-regulated "
                        "demonstrator would have answered the noisy reading (not in the paper)")
    p.add_argument("--force-offset-prob", type=float, default=0.0,
                   help="per-finger probability of a force-offset sample: the reading is shifted and the label "
                        "gets the demonstrator's answer (default 0; not in the paper)")
    p.add_argument("--force-offset-max", type=float, default=3.0,
                   help="N: largest force excess of a force-offset sample (default 3)")
    p.add_argument("--held-demos-only", action="store_true",
                   help="train only on demonstrations that kept their object through the hold (not in the paper)")
    p.add_argument("--lr-schedule", default="constant", choices=list(LR_SCHEDULES),
                   help="constant (the paper's) or cosine decay to 0 over the run (default constant)")
    p.add_argument("--closed-loop-samples", nargs="+", default=None, metavar="NPZ",
                   help="files of reforce closed-loop-samples (DAgger rounds) to mix into every batch (not in the "
                        "paper)")
    p.add_argument("--closed-loop-fraction", type=float, default=0.3,
                   help="fraction of each batch drawn from --closed-loop-samples (default 0.3)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its latest epoch checkpoint")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_train)

    c = sub.add_parser("closed-loop-samples", help="DAgger: roll a tracker out on training episodes and label "
                                                   "its states with the demonstrator",
                       description="Roll the checkpoint out in closed loop on training-split episodes under a "
                                   "perturbation suite, re-create each episode's force-regulated demonstrator "
                                   "and label every visited state with its command increment. Writes an .npz "
                                   "for reforce train --closed-loop-samples. Never reads val or test.")
    c.add_argument("--data", required=True, help="dataset folder (force-regulated demonstrations)")
    c.add_argument("--checkpoint", required=True, help="tracker checkpoint to roll out")
    c.add_argument("--out", required=True, help="output .npz")
    c.add_argument("--episodes", type=int, default=1000, help="training episodes to roll out (default 1000)")
    c.add_argument("--suite", default="default", help="perturbation suite (default: default)")
    c.add_argument("--seed", type=int, default=1, help="seed of the episode choice and perturbations (default 1)")
    c.add_argument("--held-demos-only", action="store_true",
                   help="skip episodes whose demonstration dropped its object (their labels squeeze against a "
                        "zero force reference), as reforce train --held-demos-only does")
    c.add_argument("--label-timing", default="next_command", choices=list(LABEL_TIMINGS),
                   help="as reforce train --label-timing; must match it (default next_command)")
    c.add_argument("--reference-history-frames", type=int, default=DEFAULT_REFERENCE_HISTORY_FRAMES,
                   help="control steps d back of the stored past reference; must match training's "
                        f"--reference-history-frames (default {DEFAULT_REFERENCE_HISTORY_FRAMES})")
    c.add_argument("--expert-gain-scale", type=float, default=1.0,
                   help="the relabelling demonstrator regulates force with this many times its own integral gain "
                        "(default 1: the demonstrator; not in the paper)")
    c.add_argument("--expert-excess-gain-scale", type=float, default=None,
                   help="the gain's scale while the measured force exceeds the target (default: "
                        "--expert-gain-scale); a larger one backs off an excess harder than it closes a deficit")
    c.add_argument("--expert-max-step", type=float, default=None,
                   help="largest change (rad) of a finger's force-regulation coordinate per control step for the "
                        f"relabelling demonstrator (default: the demonstrator's {MAX_REGULATION_STEP_RAD}; the "
                        f"tracker's own bound is {PolicyConfig().max_joint_update_rad}): a larger one lets the "
                        "expert back off a large excess faster (not in the paper)")
    c.add_argument("--expert-force-target", choices=list(EXPERT_FORCE_TARGETS), default="plan",
                   help="what the relabelling demonstrator regulates toward: its planned target (default), the "
                        "force reference F* the rollout was given (a future-window mean), or the demonstration's "
                        "instantaneous force, the error metric's F_ref; both of the last two fall to 0 where a "
                        "demonstration dropped its object (not in the paper)")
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
    from reforce_core.tracker.closed_loop import ClosedLoopConfig, ExpertConfig, generate_closed_loop_samples

    summary = generate_closed_loop_samples(
        ClosedLoopConfig(data=args.data, checkpoint=args.checkpoint, episodes=args.episodes, suite=args.suite,
                         seed=args.seed, workers=args.workers, backend=args.backend, ray_address=args.ray_address,
                         reference_history_frames=args.reference_history_frames,
                         held_demos_only=args.held_demos_only, label_timing=args.label_timing,
                         expert=ExpertConfig(args.expert_gain_scale, args.expert_force_target,
                                             args.expert_excess_gain_scale, args.expert_max_step)),
        args.out, progress=not args.quiet)
    skipped = (f" ({summary['skipped_dropped_demos']} demonstrations that dropped their object skipped)"
               if summary["held_demos_only"] else "")
    print(f"wrote {args.out}: {summary['samples']} samples from {summary['episodes_kept']} of "
          f"{summary['episodes_requested']} rollouts{skipped}")
    return 0
