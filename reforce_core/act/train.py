"""Training one ACT reference policy per task on its demonstrations.

``train_act`` fits the normalisation on every frame, then runs ``epochs``
passes of AdamW over that epoch's 10 Hz anchors (each demonstration from a
fresh random offset; ``dataset.epoch_anchors``), minimising the masked
L_q + lambda_F · L_F (``model.masked_chunk_loss``, standardised units). It
writes ``act.pt`` (self-describing), ``history.json`` and ``loss.png`` to the
run folder.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from reforce_core.act.checkpoint import act_checkpoint_payload
from reforce_core.act.config import ACTTrainConfig
from reforce_core.act.dataset import AnchorBatch, Demonstration, anchor_period_steps, epoch_anchors
from reforce_core.act.model import ACTPolicy, masked_chunk_loss
from reforce_core.act.normalization import ACTNormalizer, fit_normalizer
from reforce_core.data.storage import DatasetReader
from reforce_core.hand.spec import HandSpec
from reforce_core.tracker.checkpoint import save_checkpoint

FINAL_CHECKPOINT = "act.pt"
HISTORY_FILE = "history.json"
LOSS_PLOT = "loss.png"
TIMELINE_KEYS = ("contact", "squeeze_end", "hold_end", "release_end")


@dataclass
class ACTTrainResult:
    run_dir: Path
    checkpoint: Path
    history: dict


def dataset_summary(demos: list[Demonstration], source: str = "") -> dict:
    """What the policy was trained on: counts, lengths (steps), rate (Hz), the nominal duration (s,
    mean length) that drives the phase clock, and the mean task timeline as fractions of it."""
    lengths = np.array([d.n_steps for d in demos])
    rates = {d.control_rate_hz for d in demos}
    if len(rates) != 1:
        raise ValueError(f"demonstrations at different control rates: {sorted(rates)} Hz")
    rate = rates.pop()
    fractions: dict[str, float] = {}
    for key in TIMELINE_KEYS:
        values = [d.timeline_s[key] / ((d.n_steps - 1) / rate) for d in demos
                  if d.timeline_s and key in d.timeline_s]
        if values:
            fractions[key] = float(np.mean(values))
    return {"source": source, "demonstrations": len(demos), "episode_indices": [d.episode_index for d in demos],
            "steps_min": int(lengths.min()), "steps_max": int(lengths.max()), "steps_mean": float(lengths.mean()),
            "control_rate_hz": float(rate), "nominal_duration_s": float((lengths.mean() - 1) / rate),
            "timeline_fractions": fractions}


def standardized_tensors(batch: AnchorBatch, normalizer: ACTNormalizer, device) -> dict[str, torch.Tensor]:
    def tensor(array):
        return torch.as_tensor(np.asarray(array, dtype=np.float32), device=device)
    return {"history": tensor(normalizer.standardize_joints(batch.history)), "phase": tensor(batch.phase),
            "q_target": tensor(normalizer.standardize_joints(batch.q_target)),
            "force_target": tensor(normalizer.standardize_forces(batch.force_target)),
            "valid": tensor(batch.valid)}


def write_loss_plot(history: dict, path: Path) -> Path:
    """L, L_q and L_F per epoch (log scale), PNG via the Agg canvas (no display needed)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(6, 3.5))
    FigureCanvasAgg(figure)
    axes = figure.add_subplot(1, 1, 1)
    epochs = np.arange(1, len(history["loss"]) + 1)
    for key, label in (("loss", "L = L_q + λ_F L_F"), ("loss_q", "L_q (joints)"), ("loss_f", "L_F (forces)")):
        axes.plot(epochs, history[key], label=label)
    axes.set_yscale("log")
    axes.set_xlabel("epoch")
    axes.set_ylabel("masked MSE (standardised units)")
    axes.set_title(f"ACT reference policy: {history.get('task', '')}")
    axes.grid(True, alpha=0.3)
    axes.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    return path


def train_act(demos: list[Demonstration], task: str, spec: HandSpec, run_dir: Path | str,
              config: ACTTrainConfig | None = None, source: str = "", progress: bool = True,
              weight_dtype: str = "float32") -> ACTTrainResult:
    """Train the ACT policy of ``task`` on ``demos`` (q_ref [T, J] rad, F_ref [T, F] N each);
    ``weight_dtype`` of the stored weights ("float16" for shipped checkpoints)."""
    config = config or ACTTrainConfig()
    if not demos:
        raise ValueError("no demonstrations to train on")
    for d in demos:
        if d.q_ref.shape[1] != spec.n_joints or d.force_ref.shape[1] != spec.n_fingers:
            raise ValueError(f"demonstration {d.episode_index} has {d.q_ref.shape[1]} joints and "
                             f"{d.force_ref.shape[1]} forces; hand '{spec.name}' has {spec.n_joints} and "
                             f"{spec.n_fingers}")
    if config.device == "cuda" and not torch.cuda.is_available():
        raise ValueError("--device cuda was asked for but torch sees no CUDA device")
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    device = torch.device(config.device)
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    policy_config = config.policy
    summary = dataset_summary(demos, source)
    normalizer = fit_normalizer([d.q_ref for d in demos], [d.force_ref for d in demos],
                                policy_config.force_log_scale_n, policy_config.std_floor)
    period = anchor_period_steps(summary["control_rate_hz"], config.anchor_rate_hz)
    network = ACTPolicy(spec.n_joints, spec.n_fingers, policy_config).to(device)
    optimizer = torch.optim.AdamW(network.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=config.epochs)
    history = {"task": task, "loss": [], "loss_q": [], "loss_f": [], "anchors_per_epoch": []}
    bar = tqdm(range(config.epochs), desc=f"train-act {task}", unit="epoch", disable=not progress)
    for _ in bar:
        network.train()
        data = standardized_tensors(epoch_anchors(demos, policy_config, period, rng), normalizer, device)
        n = data["history"].shape[0]
        order = torch.as_tensor(rng.permutation(n), device=device)
        totals = np.zeros(3)
        for start in range(0, n, config.batch_size):
            idx = order[start:start + config.batch_size]
            q_pred, f_pred = network(data["history"][idx], data["phase"][idx])
            loss, loss_q, loss_f = masked_chunk_loss(q_pred, data["q_target"][idx], f_pred,
                                                     data["force_target"][idx], data["valid"][idx],
                                                     config.lambda_force)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(network.parameters(), config.grad_clip)
            optimizer.step()
            totals += np.array([loss.item(), loss_q.item(), loss_f.item()]) * len(idx)
        scheduler.step()
        totals /= n
        for key, value in zip(("loss", "loss_q", "loss_f"), totals):
            history[key].append(float(value))
        history["anchors_per_epoch"].append(int(n))
        bar.set_postfix(loss=f"{totals[0]:.4f}", L_q=f"{totals[1]:.4f}", L_F=f"{totals[2]:.4f}")
    network.eval()
    payload = act_checkpoint_payload(task=task, state_dict=network.state_dict(), hand_spec=spec,
                                     model_config=policy_config, training_config=config.to_dict(),
                                     normalizer=normalizer, dataset_summary=summary, history=history,
                                     weight_dtype=weight_dtype)
    checkpoint = save_checkpoint(run_dir / FINAL_CHECKPOINT, payload)
    (run_dir / HISTORY_FILE).write_text(json.dumps(history, indent=1))
    write_loss_plot(history, run_dir / LOSS_PLOT)
    return ACTTrainResult(run_dir, checkpoint, history)


def demonstrations_from_dataset(path: Path | str) -> list[Demonstration]:
    """Every successfully recorded episode of a dataset folder (generator or bag2dataset output)."""
    reader = DatasetReader(path)
    demos = [Demonstration.from_record(r) for r in reader.iter_episodes() if not r.failed]
    if not demos:
        raise ValueError(f"{path} holds no successfully recorded episodes")
    return demos
