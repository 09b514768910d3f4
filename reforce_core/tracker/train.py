"""Behaviour-cloning training of the ReForce tracker.

One run (``train_tracker``):

1. Standardisation statistics from one streaming pass over the train split.
2. Validation samples: Base samples of the val split without any
   perturbation or augmentation (at most ``val_max_samples``), so the
   validation loss is the clean one-step fit and comparable across mixtures.
3. ``epochs`` × ``steps_per_epoch`` AdamW steps on batches from a
   ``SampleStream`` (bounded shuffle buffer). Epoch e's stream is a pure
   function of (seed, e): its random generator is ``SeedSequence([seed, e])``
   and its episode order ``shuffle_seed`` comes from (seed, e, pass). So a run
   resumed from an epoch checkpoint (weights, optimizer and torch RNG state)
   reproduces the uninterrupted run exactly.
4. Per epoch: validation loss, ``checkpoints/epoch_NNN.pt``, ``history.json``
   and ``loss.png``. At the end: the self-describing ``tracker.pt``.

Losses are finger-balanced MSE (rad²) of Δq, see ``model.finger_balanced_mse``.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from reforce_core.hand.spec import HandSpec
from reforce_core.tracker.checkpoint import checkpoint_payload, load_checkpoint, save_checkpoint
from reforce_core.tracker.closed_loop import load_closed_loop_samples
from reforce_core.tracker.config import TrainConfig
from reforce_core.tracker.layout import FingerLayout, input_dim
from reforce_core.tracker.model import ReForcePolicy, finger_balanced_mse, finger_joint_weights
from reforce_core.tracker.normalization import InputNormalizer, compute_normalizer
from reforce_core.tracker.samples import EpisodeSource, SampleBuilder, SampleStream, collect_samples

FINAL_CHECKPOINT = "tracker.pt"
EPOCH_CHECKPOINT_DIR = "checkpoints"
HISTORY_FILE = "history.json"
LOSS_PLOT = "loss.png"


@dataclass
class TrainResult:
    run_dir: Path
    final_checkpoint: Path
    history: dict


def model_config_dict(config: TrainConfig, hand_spec: HandSpec, layout: FingerLayout) -> dict:
    policy = config.policy
    return {
        "input_variant": policy.input_variant,
        "input_dim": input_dim(policy.input_variant, hand_spec),
        "trunk_widths": list(policy.trunk_widths),
        "head_widths": list(policy.head_widths),
        "own_trunk_fingers": list(policy.own_trunk_fingers),
        "max_joint_update_rad": policy.max_joint_update_rad,
        "finger_names": list(layout.finger_names),
        "finger_joint_indices": [list(j) for j in layout.finger_joint_indices],
        "finger_trunk": list(layout.finger_trunk),
    }


def build_policy(model_config: dict, layout: FingerLayout) -> ReForcePolicy:
    return ReForcePolicy(layout, model_config["input_dim"], tuple(model_config["trunk_widths"]),
                         tuple(model_config["head_widths"]), model_config["max_joint_update_rad"])


def _stream_seed(seed: int, epoch: int, *more: int) -> np.random.SeedSequence:
    return np.random.SeedSequence([seed, epoch, *more])


def _to_tensors(normalizer: InputNormalizer, variant: str, batch) -> tuple[torch.Tensor, torch.Tensor]:
    """(standardised features, Δq label) as float32 tensors; ``batch`` is a SampleBatch or its field dict."""
    field = batch.__getitem__ if isinstance(batch, dict) else (lambda name: getattr(batch, name))
    features = normalizer.features(variant, field("q_obs"), field("force"), field("q_star"), field("force_star"))
    return (torch.from_numpy(features.astype(np.float32)),
            torch.from_numpy(np.asarray(field("delta_q"), dtype=np.float32)))


def _latest_epoch_checkpoint(run_dir: Path) -> Path | None:
    found = sorted((run_dir / EPOCH_CHECKPOINT_DIR).glob("epoch_*.pt"))
    return found[-1] if found else None


def write_loss_plot(history: dict, path: Path) -> Path:
    """Train and val loss per epoch (log scale), PNG via the Agg canvas (no display needed)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    figure = Figure(figsize=(6, 4))
    FigureCanvasAgg(figure)
    axes = figure.add_subplot(1, 1, 1)
    epochs = history["epoch"]
    axes.plot(epochs, history["train_loss"], marker="o", label="train (augmented)")
    axes.plot(epochs, history["val_loss"], marker="o", label="val (clean Base)")
    if history.get("initial_val_loss") is not None:
        axes.axhline(history["initial_val_loss"], color="grey", linestyle=":", label="val before training")
    axes.xaxis.set_major_locator(MaxNLocator(integer=True))
    axes.set_xlabel("epoch")
    axes.set_ylabel("finger-balanced MSE of Δq (rad²)")
    axes.set_yscale("log")
    axes.grid(True, alpha=0.3)
    axes.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    return path


def evaluate(policy: ReForcePolicy, features: torch.Tensor, target: torch.Tensor, joint_weights: torch.Tensor,
             batch_size: int) -> float:
    """Mean finger-balanced MSE over all rows (rad²)."""
    policy.eval()
    total = 0.0
    with torch.no_grad():
        for start in range(0, features.shape[0], batch_size):
            x, y = features[start:start + batch_size], target[start:start + batch_size]
            total += float(finger_balanced_mse(policy(x), y, joint_weights)) * x.shape[0]
    policy.train()
    return total / features.shape[0]


def train_tracker(source: EpisodeSource, run_dir: Path | str, config: TrainConfig | None = None, *,
                  resume: bool = False, progress: bool = True, dataset_summary: dict | None = None) -> TrainResult:
    """Train on ``source`` (train split; val split for validation) into ``run_dir``.

    ``resume``: continue from the latest epoch checkpoint in ``run_dir`` (its
    configuration must match, apart from a larger ``epochs``). Without it a
    ``run_dir`` that already holds checkpoints is refused.
    """
    config = config or TrainConfig()
    run_dir = Path(run_dir)
    hand_spec = source.hand_spec
    layout = FingerLayout.from_hand(hand_spec, config.policy)
    builder = SampleBuilder(hand_spec, config.samples)
    variant = config.policy.input_variant
    model_config = model_config_dict(config, hand_spec, layout)
    if dataset_summary is None:
        dataset_summary = source.summary() if hasattr(source, "summary") else {}

    resume_from = _latest_epoch_checkpoint(run_dir) if run_dir.exists() else None
    if resume and resume_from is None:
        raise ValueError(f"--resume: {run_dir} holds no epoch checkpoint to resume from")
    if not resume and (resume_from is not None or (run_dir / FINAL_CHECKPOINT).exists()):
        raise ValueError(f"{run_dir} already holds a training run; pass --resume to continue it or choose another --out")
    run_dir.mkdir(parents=True, exist_ok=True)

    torch.manual_seed(config.seed)
    policy = build_policy(model_config, layout)
    optimizer = torch.optim.AdamW(policy.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    joint_weights = finger_joint_weights(layout)
    history = {"epoch": [], "train_loss": [], "val_loss": [], "samples_per_s": [], "initial_val_loss": None}
    start_epoch = 0
    if resume:
        state = load_checkpoint(resume_from)
        hand_spec.check_same_hand(state["hand_spec"], what=f"checkpoint {resume_from}")
        saved = TrainConfig.from_dict(state["training_config"])
        if saved.resume_compatible_dict() != config.resume_compatible_dict():
            diff = sorted(k for k, v in config.resume_compatible_dict().items()
                          if saved.resume_compatible_dict().get(k) != v)
            raise ValueError(f"--resume: the configuration differs from the run in {run_dir} in: {', '.join(diff)}")
        if "optimizer_state" not in state:
            raise ValueError(f"{resume_from} is not an epoch checkpoint (no optimizer state)")
        policy.load_state_dict(state["state_dict"])
        optimizer.load_state_dict(state["optimizer_state"])
        torch.set_rng_state(state["torch_rng_state"])
        normalizer = InputNormalizer.from_dict(state["normalization"])
        history = state["history"]
        start_epoch = int(state["epoch"])
        if start_epoch > config.epochs:
            raise ValueError(f"--resume: {run_dir} already has {start_epoch} epochs; ask for at least that many "
                             f"(--epochs {start_epoch} or more)")
    else:
        normalizer, _ = compute_normalizer(source.iter_episodes("train"), builder.targets, config.normalization,
                                           hand_spec.n_joints, hand_spec.n_fingers)

    closed_loop = None
    if config.closed_loop_samples:
        loaded = [load_closed_loop_samples(path, hand_spec, config.samples.label_timing)
                  for path in config.closed_loop_samples]
        closed_loop = {name: np.concatenate([arrays[name] for arrays, _ in loaded]) for name in loaded[0][0]}
        dataset_summary = {**dataset_summary, "closed_loop_samples": [summary for _, summary in loaded]}
    val = collect_samples(source.iter_episodes("val"), builder, config.val_max_samples, augment=False)
    if val is None:
        raise ValueError("the dataset has no usable 'val' episodes to validate on")
    val_x, val_y = _to_tensors(normalizer, variant, val)
    if history.get("initial_val_loss") is None:
        history["initial_val_loss"] = evaluate(policy, val_x, val_y, joint_weights, config.val_batch_size)

    def payload(epoch: int, kind: str) -> dict:
        extra = {}
        if kind == "epoch":
            extra = {"optimizer_state": optimizer.state_dict(), "torch_rng_state": torch.get_rng_state()}
        return checkpoint_payload(state_dict=policy.state_dict(), hand_spec=hand_spec, model_config=model_config,
                                  training_config=config.to_dict(), normalization=normalizer.to_dict(),
                                  dataset_summary=dataset_summary, history=history, epoch=epoch, kind=kind, **extra)

    policy.train()
    for epoch in range(start_epoch, config.epochs):
        rng = np.random.default_rng(_stream_seed(config.seed, epoch))

        def episodes_for_pass(pass_index: int, epoch=epoch):
            order_seed = int(_stream_seed(config.seed, epoch, pass_index).generate_state(1)[0])
            return source.iter_episodes("train", shuffle_seed=order_seed)

        stream = SampleStream(episodes_for_pass, builder, config.shuffle_buffer_samples, rng, augment=True)
        closed_loop_rng = np.random.default_rng(_stream_seed(config.seed, epoch, 1 << 20))
        n_closed_loop = int(round(config.closed_loop_fraction * config.batch_size)) if closed_loop is not None else 0
        losses = []
        started = time.perf_counter()
        bar = tqdm(range(config.steps_per_epoch), desc=f"epoch {epoch + 1}/{config.epochs}", disable=not progress,
                   leave=False, dynamic_ncols=True)
        for step_in_epoch in bar:
            for group in optimizer.param_groups:
                group["lr"] = config.learning_rate_at(epoch * config.steps_per_epoch + step_in_epoch)
            batch = stream.next_batch(config.batch_size - n_closed_loop)
            if n_closed_loop:
                rows = closed_loop_rng.integers(0, closed_loop["q_obs"].shape[0], size=n_closed_loop)
                batch = {name: np.concatenate([batch[name], closed_loop[name][rows]]) for name in batch}
            x, y = _to_tensors(normalizer, variant, batch)
            loss = finger_balanced_mse(policy(x), y, joint_weights)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            losses.append(float(loss.detach()))
            bar.set_postfix(loss=f"{losses[-1]:.3e}")
        elapsed = time.perf_counter() - started
        val_loss = evaluate(policy, val_x, val_y, joint_weights, config.val_batch_size)
        history["epoch"].append(epoch + 1)
        history["train_loss"].append(float(np.mean(losses)))
        history["val_loss"].append(val_loss)
        history["samples_per_s"].append(config.steps_per_epoch * config.batch_size / max(elapsed, 1e-9))
        if progress:
            tqdm.write(f"epoch {epoch + 1}/{config.epochs}: train {history['train_loss'][-1]:.4e}  "
                       f"val {val_loss:.4e}  ({history['samples_per_s'][-1]:.0f} samples/s)")
        save_checkpoint(run_dir / EPOCH_CHECKPOINT_DIR / f"epoch_{epoch + 1:03d}.pt", payload(epoch + 1, "epoch"))
        (run_dir / HISTORY_FILE).write_text(json.dumps(history, indent=2) + "\n")
        write_loss_plot(history, run_dir / LOSS_PLOT)

    final = save_checkpoint(run_dir / FINAL_CHECKPOINT, payload(config.epochs, "final"))
    if not history["epoch"]:
        (run_dir / HISTORY_FILE).write_text(json.dumps(history, indent=2) + "\n")
    return TrainResult(run_dir=run_dir, final_checkpoint=final, history=history)
