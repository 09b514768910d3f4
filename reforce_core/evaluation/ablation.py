"""Simulation ablation of training mixture × policy input (paper §"Simulation Ablation", Table 3).

For every mixture (rows), input variant (columns) and seed, train the tracker
(``tracker.train.train_tracker`` on the dataset's train split, validation on
val) and evaluate it closed loop on one held-out set (same episodes, suite
and evaluation seed for every run). Each cell is the mean ± sample standard
deviation over seeds of E_F (N). Sizes (epochs, steps, batch, episodes) are
configurable so a small version runs quickly.

Resumable cell by cell: each (mixture, variant, seed) cell trains, evaluates and writes its own
result file (``OUT/cells/<mixture>__<variant>__seed<seed>.json``, with its schedule and evaluation
settings); a later run with the same settings reads finished cells instead of running them again, so
the grid can be finished over several runs (``max_cells`` bounds how many run now). Unfinished cells
run as parallel tasks (``parallel.map_tasks``: a process pool or Ray, ``--backend ray``), one cell
per worker, each training with one thread and evaluating inline; results do not depend on the
backend or the number of workers.

Mixtures (fractions of Base, reference-stall, pose-drift samples):
Base (1, 0, 0); Base + 20 % stall (0.8, 0.2, 0); Base + 10 % drift
(0.9, 0, 0.1); Base + both (0.7, 0.2, 0.1).
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from reforce_core.data.storage import DatasetReader
from reforce_core.evaluation.evaluate import EvalConfig, evaluate
from reforce_core.parallel import ParallelConfig, map_tasks
from reforce_core.tracker.config import PAPER_INPUT_VARIANTS, PolicyConfig, SampleConfig, TrainConfig
from reforce_core.tracker.train import FINAL_CHECKPOINT, train_tracker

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
    eval_data: str | None = None          # the held-out set evaluated on (None: ``data``'s ``split``)
    max_cells: int | None = None          # run at most this many unfinished cells now (None: all)
    table_json: str | None = None         # also write the per-cell table here (docs/results/ablation_table3.json)

    def __post_init__(self):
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
        if self.max_cells is not None and self.max_cells < 0:
            raise ValueError(f"max_cells must be >= 0, got {self.max_cells}")


# What must match for a finished cell's file to be reused (otherwise it is run again).
CELL_SETTINGS = ("data", "eval_data", "epochs", "steps_per_epoch", "batch_size", "episodes", "split", "suite",
                 "eval_seed")
# The paper's Table 3 (E_F in N, mean ± std over 3 seeds, 14,605 held-out episodes, nominal suite).
PAPER_TABLE3 = {
    "base": {"state_force_target": (0.0601, 0.0002), "pose_reference": (0.0400, 0.0013),
             "error_features": (0.0388, 0.0015)},
    "stall": {"state_force_target": (0.0592, 0.0012), "pose_reference": (0.0401, 0.0025),
              "error_features": (0.0381, 0.0005)},
    "drift": {"state_force_target": (0.0609, 0.0006), "pose_reference": (0.0396, 0.0010),
              "error_features": (0.0385, 0.0013)},
    "both": {"state_force_target": (0.0590, 0.0012), "pose_reference": (0.0396, 0.0030),
             "error_features": (0.0379, 0.0006)},
}


def cell_name(mixture: str, variant: str, seed: int) -> str:
    return f"{mixture}__{variant}__seed{seed}"


def _cell_settings(config: AblationConfig) -> dict:
    return {name: getattr(config, name) for name in CELL_SETTINGS}


def run_cell(task: dict) -> dict:
    """Train (resuming a killed training) and evaluate one cell; write and return its result dict.

    ``task``: mixture, variant, seed, out_dir and the CELL_SETTINGS."""
    name = cell_name(task["mixture"], task["variant"], task["seed"])
    run_dir = Path(task["out_dir"]) / "runs" / name
    checkpoint = run_dir / FINAL_CHECKPOINT
    if not checkpoint.exists():
        train_config = TrainConfig(epochs=task["epochs"], steps_per_epoch=task["steps_per_epoch"],
                                   batch_size=task["batch_size"], seed=task["seed"],
                                   samples=SampleConfig(mixture=MIXTURES[task["mixture"]][1]),
                                   policy=PolicyConfig(input_variant=task["variant"]))
        train_tracker(DatasetReader(task["data"]), run_dir, train_config,
                      resume=(run_dir / "checkpoints").exists(), progress=False)
    results = evaluate(EvalConfig(data=task["eval_data"] or task["data"], controllers=("reforce",),
                                  split=task["split"],
                                  episodes=task["episodes"], suite=task["suite"], seed=task["eval_seed"],
                                  checkpoint=str(checkpoint)), progress=False)
    s = results["controllers"]["reforce"]
    cell = {"mixture": task["mixture"], "variant": task["variant"], "seed": task["seed"],
            **{key: task[key] for key in CELL_SETTINGS}, "checkpoint": str(checkpoint),
            "episodes_evaluated": len(results["dataset"]["evaluated_episodes"]),
            "e_f_n": s["e_f_n"], "e_f_ci95_n": s["ci95"]["e_f_n"], "sim_failed": s["sim_failed"],
            "force_safe_success_rate": s["force_safe_success_rate"], "over_force": s["over_force"],
            "severe_missing_contact": s["severe_missing_contact"],
            "evaluated_episode_indices": results["dataset"]["evaluated_episodes"]}
    path = Path(task["out_dir"]) / "cells" / f"{name}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_suffix(".json.partial")
    partial.write_text(json.dumps(cell, indent=1))
    partial.replace(path)   # a cell file exists only once it is complete
    return cell


def _finished_cell(path: Path, settings: dict) -> dict | None:
    if not path.exists():
        return None
    try:
        cell = json.loads(path.read_text())
    except json.JSONDecodeError:
        return None
    return cell if all(cell.get(key) == value for key, value in settings.items()) else None


def format_markdown(cells: dict, config: AblationConfig) -> str:
    """Rows = mixtures, columns = input variants; 'mean ± std' of E_F (N) over the finished seeds
    (with their count when not all are finished; '—' for none), lowest in bold."""
    means = {k: v["mean"] for k, v in cells.items() if v["values"] and np.isfinite(v["mean"])}
    best = min(means, key=means.get) if means else None
    header = "| Training distribution | " + " | ".join(VARIANT_HEADERS[v] for v in config.variants) + " |"
    lines = [header, "|---|" + "---|" * len(config.variants)]
    for m in config.mixtures:
        row = [MIXTURES[m][0]]
        for v in config.variants:
            cell = cells[f"{m}/{v}"]
            if not cell["values"]:
                row.append("—")
                continue
            text = (f"{cell['mean']:.4f} ± {cell['std']:.4f}" if len(cell["values"]) > 1
                    else f"{cell['mean']:.4f}")
            if len(cell["values"]) < len(config.seeds):
                text += f" ({len(cell['values'])} of {len(config.seeds)} seeds)"
            row.append(f"**{text}**" if f"{m}/{v}" == best else text)
        lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    lines.append(f"E_F (N), mean ± sample std over seeds {list(config.seeds)}; {config.episodes} '{config.split}' "
                 f"episodes, suite '{config.suite}', eval seed {config.eval_seed}; training {config.epochs} epochs × "
                 f"{config.steps_per_epoch} steps, batch {config.batch_size}.")
    return "\n".join(lines)


def compare_with_paper(cells: dict, config: AblationConfig) -> list[dict]:
    """The paper's three orderings, point by point, on the cells finished so far: per mixture, the pose
    reference beats state + force target and the error features are the best column; per variant,
    both augmentations are the best row. Each point: the claim, what was compared, the values and
    whether it holds here (None where a cell is missing)."""
    def mean(m, v):
        cell = cells.get(f"{m}/{v}")
        return cell["mean"] if cell and cell["values"] else None

    points = []
    for m in config.mixtures:
        if {"state_force_target", "pose_reference"} <= set(config.variants):
            a, b = mean(m, "pose_reference"), mean(m, "state_force_target")
            points.append({"claim": "pose reference helps", "mixture": m, "values": [a, b],
                           "holds": None if None in (a, b) else bool(a < b)})
        if "error_features" in config.variants and len(config.variants) > 1:
            row = {v: mean(m, v) for v in config.variants}
            points.append({"claim": "error features are best", "mixture": m, "values": row,
                           "holds": None if None in row.values() else bool(min(row, key=row.get) == "error_features")})
    if "both" in config.mixtures and len(config.mixtures) > 1:
        for v in config.variants:
            column = {m: mean(m, v) for m in config.mixtures}
            points.append({"claim": "both augmentations are best", "variant": v, "values": column,
                           "holds": None if None in column.values() else bool(min(column, key=column.get) == "both")})
    return points


def run_ablation(config: AblationConfig, progress: bool = True) -> dict:
    """Run the unfinished cells (up to ``max_cells``), read the finished ones, and write the table
    (ablation.md / ablation.json into out_dir, and ``table_json`` when given)."""
    out = Path(config.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    settings = _cell_settings(config)
    finished, todo = {}, []
    # Seed-major order: a grid cut off after k x (mixtures x variants) cells is a whole table for k seeds.
    for seed in config.seeds:
        for m in config.mixtures:
            for v in config.variants:
                name = cell_name(m, v, seed)
                cell = _finished_cell(out / "cells" / f"{name}.json", settings)
                if cell is not None:
                    finished[name] = cell
                else:
                    todo.append({"mixture": m, "variant": v, "seed": seed, "out_dir": str(out), **settings})
    skipped = len(finished)
    run_now = todo if config.max_cells is None else todo[:config.max_cells]
    for task, cell in zip(run_now, map_tasks(run_cell, run_now, ParallelConfig(config.backend, config.workers,
                                                                                 config.ray_address),
                                             progress=progress, desc="ablation", unit="cell")):
        finished[cell_name(task["mixture"], task["variant"], task["seed"])] = cell
    runs = [finished[cell_name(m, v, seed)] for m in config.mixtures for v in config.variants
            for seed in config.seeds if cell_name(m, v, seed) in finished]
    cells = {}
    for m in config.mixtures:
        for v in config.variants:
            values = [r["e_f_n"] for r in runs if r["mixture"] == m and r["variant"] == v]
            cells[f"{m}/{v}"] = {"values": values, "mean": float(np.mean(values)) if values else float("nan"),
                                 "std": float(np.std(values, ddof=1)) if len(values) > 1 else float("nan")}
    markdown = format_markdown(cells, config)
    pending = [cell_name(m, v, seed) for m in config.mixtures for v in config.variants for seed in config.seeds
               if cell_name(m, v, seed) not in finished]
    result = {"config": asdict(config), "cells": cells, "runs": runs, "markdown": markdown,
              "cells_reused": skipped, "cells_run": len(run_now), "cells_pending": pending,
              "paper_table3": {m: {v: list(value) for v, value in row.items()} for m, row in PAPER_TABLE3.items()},
              "orderings_vs_paper": compare_with_paper(cells, config)}
    (out / "ablation.md").write_text(markdown + "\n")
    (out / "ablation.json").write_text(json.dumps(result, indent=1))
    if config.table_json:
        table = {key: result[key] for key in ("config", "cells", "markdown", "cells_pending", "paper_table3",
                                              "orderings_vs_paper")}
        table["entries"] = [{key: r[key] for key in ("mixture", "variant", "seed", "epochs", "steps_per_epoch",
                                                      "batch_size", "episodes_evaluated", "split", "suite",
                                                      "e_f_n", "e_f_ci95_n")} for r in runs]
        path = Path(config.table_json)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(table, indent=1))
    return result
