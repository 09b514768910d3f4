"""Simulation ablation of training mixture × policy input (paper §"Simulation Ablation", Table 3).

For every mixture (rows), input variant (columns) and seed, train the tracker
(``tracker.train.train_tracker`` on the dataset's train split, validation on
val) and evaluate it closed loop on one held-out set (same episodes, suite
and evaluation seed for every run). Each cell is the mean ± sample standard
deviation over seeds of E_F (N). Sizes (epochs, steps, batch, episodes) are
configurable so a small version runs quickly.

Mixtures (fractions of Base, reference-stall, pose-drift samples):
Base (1, 0, 0); Base + 20 % stall (0.8, 0.2, 0); Base + 10 % drift
(0.9, 0, 0.1); Base + both (0.7, 0.2, 0.1).
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from reforce_core.parallel import ParallelConfig

MIXTURES = {
    "base": ("Base", (1.0, 0.0, 0.0)),
    "stall": ("Base + Reference-stall aug.", (0.8, 0.2, 0.0)),
    "drift": ("Base + Pose-drift aug.", (0.9, 0.0, 0.1)),
    "both": ("Base + Both aug.", (0.7, 0.2, 0.1)),
}
VARIANT_HEADERS = {
    "state_force_target": "State + force target",
    "pose_reference": "+ pose reference",
    "error_features": "+ error features",
}


def _names(value, valid, what: str) -> tuple[str, ...]:
    names = tuple(v.strip() for v in value.split(",") if v.strip()) if isinstance(value, str) else tuple(value)
    unknown = [n for n in names if n not in valid]
    if unknown or not names:
        raise ValueError(f"unknown {what} {', '.join(unknown) or '(none given)'}; valid: {', '.join(valid)}")
    return names


@dataclass
class AblationConfig:
    data: str
    out_dir: str
    mixtures: tuple[str, ...] = tuple(MIXTURES)
    variants: tuple[str, ...] = tuple(VARIANT_HEADERS)
    seeds: tuple[int, ...] = (0, 1, 2)
    epochs: int = 20
    steps_per_epoch: int = 500
    batch_size: int = 1024
    episodes: int = 20
    split: str = "test"
    suite: str = "nominal"
    eval_seed: int = 0
    workers: int = 1
    backend: str = "process"
    ray_address: str | None = None

    def __post_init__(self):
        from reforce_core.tracker.config import PAPER_INPUT_VARIANTS

        self.mixtures = _names(self.mixtures, tuple(MIXTURES), "mixture")
        self.variants = _names(self.variants, PAPER_INPUT_VARIANTS, "input variant")
        if isinstance(self.seeds, str):
            self.seeds = tuple(int(s) for s in self.seeds.split(",") if s.strip())
        self.seeds = tuple(int(s) for s in self.seeds)
        if not self.seeds:
            raise ValueError("name at least one training seed")
        if self.split == "train":
            raise ValueError("the ablation evaluates on a held-out split (val or test), not on 'train'")
        ParallelConfig(self.backend, self.workers, self.ray_address)  # validates backend, workers, ray_address


def format_markdown(cells: dict, config: AblationConfig) -> str:
    """Rows = mixtures, columns = input variants; 'mean ± std (n seeds)' of E_F (N), lowest in bold."""
    means = {k: v["mean"] for k, v in cells.items() if np.isfinite(v["mean"])}
    best = min(means, key=means.get) if means else None
    header = "| Training distribution | " + " | ".join(VARIANT_HEADERS[v] for v in config.variants) + " |"
    lines = [header, "|---|" + "---|" * len(config.variants)]
    for m in config.mixtures:
        row = [MIXTURES[m][0]]
        for v in config.variants:
            cell = cells[f"{m}/{v}"]
            text = (f"{cell['mean']:.4f} ± {cell['std']:.4f}" if len(cell["values"]) > 1
                    else f"{cell['mean']:.4f}")
            row.append(f"**{text}**" if f"{m}/{v}" == best else text)
        lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    lines.append(f"E_F (N), mean ± sample std over seeds {list(config.seeds)}; {config.episodes} '{config.split}' "
                 f"episodes, suite '{config.suite}', eval seed {config.eval_seed}; training {config.epochs} epochs × "
                 f"{config.steps_per_epoch} steps, batch {config.batch_size}.")
    return "\n".join(lines)


def run_ablation(config: AblationConfig, progress: bool = True) -> dict:
    """Train and evaluate every (mixture, variant, seed); write ablation.md / ablation.json into out_dir."""
    from reforce_core.data.storage import DatasetReader
    from reforce_core.evaluation.evaluate import EvalConfig, evaluate
    from reforce_core.tracker.config import PolicyConfig, SampleConfig, TrainConfig
    from reforce_core.tracker.train import FINAL_CHECKPOINT, train_tracker

    out = Path(config.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    reader = DatasetReader(config.data)
    runs = []
    for m in config.mixtures:
        for v in config.variants:
            for seed in config.seeds:
                run_dir = out / "runs" / f"{m}__{v}__seed{seed}"
                checkpoint = run_dir / FINAL_CHECKPOINT
                if not checkpoint.exists():   # a finished run is reused (the ablation can be resumed)
                    train_config = TrainConfig(epochs=config.epochs, steps_per_epoch=config.steps_per_epoch,
                                               batch_size=config.batch_size, seed=seed,
                                               samples=SampleConfig(mixture=MIXTURES[m][1]),
                                               policy=PolicyConfig(input_variant=v))
                    train_tracker(reader, run_dir, train_config, resume=(run_dir / "checkpoints").exists(),
                                  progress=progress)
                results = evaluate(EvalConfig(data=config.data, controllers=("reforce",), split=config.split,
                                              episodes=config.episodes, suite=config.suite, seed=config.eval_seed,
                                              checkpoint=str(checkpoint), workers=config.workers,
                                              backend=config.backend, ray_address=config.ray_address),
                                   progress=False)
                s = results["controllers"]["reforce"]
                runs.append({"mixture": m, "variant": v, "seed": seed, "checkpoint": str(checkpoint),
                             "e_f_n": s["e_f_n"], "sim_failed": s["sim_failed"],
                             "force_safe_success_rate": s["force_safe_success_rate"],
                             "episodes": results["dataset"]["evaluated_episodes"]})
    cells = {}
    for m in config.mixtures:
        for v in config.variants:
            values = [r["e_f_n"] for r in runs if r["mixture"] == m and r["variant"] == v]
            cells[f"{m}/{v}"] = {"values": values, "mean": float(np.mean(values)),
                                 "std": float(np.std(values, ddof=1)) if len(values) > 1 else float("nan")}
    markdown = format_markdown(cells, config)
    result = {"config": asdict(config), "cells": cells, "runs": runs, "markdown": markdown}
    (out / "ablation.md").write_text(markdown + "\n")
    (out / "ablation.json").write_text(json.dumps(result, indent=1))
    return result
