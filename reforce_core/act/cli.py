"""``reforce train-act``: train one ACT reference policy per task on its demonstrations."""
from __future__ import annotations

from pathlib import Path


def _train_act(args) -> int:
    from reforce_core.act.config import ACTConfig, ACTTrainConfig
    from reforce_core.act.train import demonstrations_from_dataset, train_act
    from reforce_core.hand import load_hand_spec

    defaults = ACTTrainConfig()
    policy = ACTConfig(history_frames=args.history, chunk_length=args.chunk, model_width=args.model_width,
                       feedforward_width=args.feedforward, decoder_layers=args.layers)
    config = ACTTrainConfig(policy=policy, anchor_rate_hz=args.anchor_rate, lambda_force=args.lambda_force,
                            epochs=args.epochs if args.epochs is not None else defaults.epochs,
                            batch_size=args.batch_size, lr=args.lr, seed=args.seed, device=args.device)
    demos = demonstrations_from_dataset(args.data)
    result = train_act(demos, args.task, load_hand_spec(), Path(args.out), config, source=str(args.data),
                       progress=not args.quiet, weight_dtype=args.weight_dtype)
    history = result.history
    print(f"wrote {result.checkpoint} (task {args.task}, {len(demos)} demonstrations, final loss "
          f"{history['loss'][-1]:.4e}: L_q {history['loss_q'][-1]:.4e}, L_F {history['loss_f'][-1]:.4e}); "
          f"loss plot {result.run_dir / 'loss.png'}")
    return 0


def register(sub) -> None:
    from reforce_core.act.config import ACTConfig, ACTTrainConfig

    policy, train = ACTConfig(), ACTTrainConfig()
    p = sub.add_parser("train-act", help="train an ACT reference policy (motion + force chunks) for one task",
                       description="Train the ACT reference policy of one task (paper §3.3) on a dataset folder "
                                   "of demonstrations (generator or bag2dataset output): the commanded "
                                   "(retargeted) joints and the measured (calibrated) forces at the control rate, "
                                   "anchors at --anchor-rate. Writes RUN/act.pt, RUN/history.json, RUN/loss.png.")
    p.add_argument("--data", required=True, help="dataset folder of the task's demonstrations")
    p.add_argument("--task", required=True, help="task name stored in the checkpoint (e.g. paper_cup, tongs)")
    p.add_argument("--out", required=True, help="run folder")
    p.add_argument("--epochs", type=int, default=None, help=f"training epochs (default {train.epochs})")
    p.add_argument("--batch-size", type=int, default=train.batch_size, help=f"default {train.batch_size}")
    p.add_argument("--lr", type=float, default=train.lr, help=f"AdamW learning rate (default {train.lr})")
    p.add_argument("--lambda-force", type=float, default=train.lambda_force,
                   help=f"weight of the force loss L_F (default {train.lambda_force})")
    p.add_argument("--anchor-rate", type=float, default=train.anchor_rate_hz,
                   help=f"training anchors per second of demonstration (Hz, default {train.anchor_rate_hz})")
    p.add_argument("--history", type=int, default=policy.history_frames,
                   help=f"history frames H (default {policy.history_frames})")
    p.add_argument("--chunk", type=int, default=policy.chunk_length,
                   help=f"chunk length C in control steps (default {policy.chunk_length})")
    p.add_argument("--model-width", type=int, default=policy.model_width,
                   help=f"decoder width (default {policy.model_width}, the paper's)")
    p.add_argument("--feedforward", type=int, default=policy.feedforward_width,
                   help=f"decoder feed-forward width (default {policy.feedforward_width}, the paper's)")
    p.add_argument("--layers", type=int, default=policy.decoder_layers,
                   help=f"layers per decoder (default {policy.decoder_layers}, the paper's)")
    p.add_argument("--seed", type=int, default=train.seed, help=f"default {train.seed}")
    p.add_argument("--device", choices=("cpu", "cuda"), default="cpu", help="torch device (default cpu)")
    p.add_argument("--weight-dtype", choices=("float32", "float16"), default="float32",
                   help="dtype of the stored weights (float16 halves the file; the shipped models use it)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_train_act)
