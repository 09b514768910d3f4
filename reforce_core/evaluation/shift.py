"""The shift suite: held-out sets generated with settings outside the training ranges, every
controller evaluated on each (issue 17 item 8).

Each ``config/datasets/shift_*.yaml`` is a generator config that moves one axis (or all of them, in
``shift_combined``) outside the ranges the training data was drawn from, with every family in the
test split. ``run_shift_suite`` generates each set (``data.runner.generate_dataset``, resumable: a
set on disk is continued or reused), evaluates the controllers on all of its test episodes, and
returns one row per set and controller with every metric and its 95 % interval, and ReForce's E_F
ratio to admittance and replay (paired bootstrap). Nothing is trained or tuned on these sets.
``wide_shift_configs`` is a second, wider suite (``reforce shift-suite --wide``).
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import yaml

from reforce_core.data.generator import GeneratorConfig
from reforce_core.data.runner import generate_dataset
from reforce_core.evaluation.evaluate import EvalConfig, evaluate
from reforce_core.paths import shipped_dir

SHIFT_SEED = 2   # base seed of every shift set: other object instances than the training set's (0) and heldout's (1)


def default_shift_configs() -> list[Path]:
    """The shipped shift configs (config/datasets/shift_*.yaml), sorted by name."""
    return sorted((shipped_dir("config") / "datasets").glob("shift_*.yaml"))


def wide_shift_configs() -> list[Path]:
    """The wider suite (config/datasets/shift_wide/shift_*.yaml), sorted by name: contact timing and placement
    further out than the shipped suite, and the other side of training on timing, size, mass, friction,
    stiffness, force levels and the palm gap (docs/RESULTS.md, "A wider shift suite")."""
    return sorted((shipped_dir("config") / "datasets" / "shift_wide").glob("shift_*.yaml"))


@dataclass
class ShiftSuiteConfig:
    out_dir: str
    configs: tuple[str, ...] = field(default_factory=tuple)   # empty: default_shift_configs()
    episodes: int = 200
    seed: int = SHIFT_SEED
    controllers: tuple[str, ...] = ("replay", "admittance", "reforce")
    checkpoint: str | None = None
    admittance_gains: str | None = None
    suite: str = "default"
    eval_seed: int = 0
    workers: int = 1
    backend: str = "process"
    ray_address: str | None = None
    reforce_envelope: str | dict = "checkpoint"   # as EvalConfig.reforce_envelope
    reference_delay_steps: dict = field(default_factory=dict)   # as EvalConfig.reference_delay_steps

    def __post_init__(self):
        if isinstance(self.configs, str):
            self.configs = tuple(c for c in self.configs.split(",") if c)
        self.configs = tuple(str(c) for c in (self.configs or default_shift_configs()))
        if not self.configs:
            raise ValueError("no shift configs given and none found in config/datasets/shift_*.yaml")
        if isinstance(self.controllers, str):
            self.controllers = tuple(c.strip() for c in self.controllers.split(",") if c.strip())
        if self.episodes < 1:
            raise ValueError(f"episodes must be at least 1, got {self.episodes}")


def load_shift_config(path: str | Path) -> GeneratorConfig:
    """The generator config of one shift set (a YAML mapping of GeneratorConfig fields)."""
    try:
        data = yaml.safe_load(Path(path).read_text()) or {}
    except (OSError, yaml.YAMLError) as err:
        raise ValueError(f"cannot read shift config {path}: {str(err).splitlines()[0]}") from None
    if not isinstance(data, dict):
        raise ValueError(f"shift config {path} must hold a mapping of generator config fields")
    return GeneratorConfig.from_dict(data)


def shift_name(path: str | Path) -> str:
    """'shift_mass.yaml' -> 'mass'."""
    stem = Path(path).stem
    return stem[len("shift_"):] if stem.startswith("shift_") else stem


def summary_row(results: dict) -> dict:
    """The figures of one evaluation that the suite's table reports, per controller."""
    keys = ("episodes", "completed", "e_f_n", "force_safe_success", "over_force", "over_force_at_first_touch",
            "severe_missing_contact", "held", "mean_active_fingers", "mean_active_fingers_time_avg", "ci95", "sim_failed")
    row = {"controllers": {name: {k: s.get(k) for k in keys} for name, s in results["controllers"].items()},
           "demonstration": results["demonstration"]}
    for key in ("reforce_over_admittance", "reforce_over_replay"):
        row[key] = results.get(key)
        row[f"{key}_ci95"] = results.get(f"{key}_ci95")
    row["reforce_minus_admittance"] = results.get("reforce_minus_admittance")
    return row


def run_shift_suite(config: ShiftSuiteConfig, progress: bool = True) -> dict:
    """Generate (or reuse) every shift set and evaluate the controllers on it; see the module docstring."""
    sets = {}
    for path in config.configs:
        name = shift_name(path)
        generator = load_shift_config(path)
        data_dir = Path(config.out_dir) / name
        generate_dataset(data_dir, episodes=config.episodes, base_seed=config.seed, config=generator,
                         workers=config.workers, backend=config.backend, ray_address=config.ray_address,
                         progress=progress)
        results = evaluate(EvalConfig(data=str(data_dir), controllers=config.controllers, split="test",
                                      episodes=config.episodes, suite=config.suite, seed=config.eval_seed,
                                      checkpoint=config.checkpoint, admittance_gains=config.admittance_gains,
                                      workers=config.workers, backend=config.backend,
                                      ray_address=config.ray_address, reforce_envelope=config.reforce_envelope,
                                      reference_delay_steps=config.reference_delay_steps),
                           progress=progress)
        sets[name] = {"config_file": str(path), "data": str(data_dir), **summary_row(results)}
    return {"config": asdict(config), "sets": sets}


def format_shift_table(result: dict) -> str:
    """Markdown: a row per (set, controller) with E_F, ratios, successes, over-force (in brackets: those at a
    finger's first touch, where results carry it), severe missing, held."""
    lines = ["| set | controller | E_F (N) [95 %] | success | over-F (at first touch) | sev.miss | held | act.fing | "
             "act.t-avg |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, row in result["sets"].items():
        for controller, s in row["controllers"].items():
            low, high = s["ci95"]["e_f_n"]
            impacts = s.get("over_force_at_first_touch")
            over = f"{s['over_force']}" + ("" if impacts is None else f" ({impacts})")
            lines.append(f"| {name} | {controller} | {s['e_f_n']:.4f} [{low:.4f}, {high:.4f}] | "
                         f"{s['force_safe_success']}/{s['episodes']} | {over} | "
                         f"{s['severe_missing_contact']} | {s['held']} | {s['mean_active_fingers']:.2f} | "
                         f"{s['mean_active_fingers_time_avg']:.2f} |")
        d = row["demonstration"]
        lines.append(f"| {name} | (demo) | — | {d['force_safe_success']}/{d['episodes']} | {d['over_force']} | "
                     f"{d['severe_missing_contact']} | {d.get('held', '—')} | {d['mean_active_fingers']:.2f} | "
                     f"{d.get('mean_active_fingers_time_avg', float('nan')):.2f} |")
    lines.append("")
    lines.append("| set | reforce / admittance [95 %] | reforce / replay [95 %] |")
    lines.append("|---|---|---|")
    for name, row in result["sets"].items():
        cells = []
        for key in ("reforce_over_admittance", "reforce_over_replay"):
            value, interval = row.get(key), row.get(f"{key}_ci95")
            cells.append("—" if value is None else
                         f"{value:.3f}" + (f" [{interval[0]:.3f}, {interval[1]:.3f}]" if interval else ""))
        lines.append(f"| {name} | {cells[0]} | {cells[1]} |")
    return "\n".join(lines)


def write_shift_result(result: dict, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=1, allow_nan=True))
    return path
