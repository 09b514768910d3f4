"""Tuning the admittance baseline's gains by random search on validation episodes (never test).

Search space (log-uniform draws; trial 0 is ``AdmittanceGains()``'s defaults):

=====================  ===============  ============
gain                   range            unit
=====================  ===============  ============
k_p                    0.2 … 5          1 (N per N)
k_d                    0.001 … 0.1      s
mass_kg (M)            0.01 … 0.5       kg
damping (B)            2 … 100          N·s/m
stiffness (K)          20 … 1000        N/m
damping_lambda (λ)     0.002 … 0.05     m
=====================  ===============  ============

Each trial runs the admittance controller on the same validation scenarios
(``suite``, ``seed``) and scores::

    objective = E_F + over_force_penalty_n · (over-force rate) + 1 N · (sim-failure rate)

(N; lower is better): force tracking first, with a price on unsafe grasps
and on settings that make the simulation diverge. The best trial's gains are
written as JSON (``{"gains": {...}, ...}``, read by ``AdmittanceGains.load``).
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from reforce_core.controllers.admittance_rule import AdmittanceGains
from reforce_core.data.splits import check_split_name
from reforce_core.evaluation.evaluate import EvalConfig, evaluate
from reforce_core.parallel import ParallelConfig

SEARCH_SPACE = {
    "k_p": (0.2, 5.0),
    "k_d": (0.001, 0.1),
    "mass_kg": (0.01, 0.5),
    "damping_ns_per_m": (2.0, 100.0),
    "stiffness_n_per_m": (20.0, 1000.0),
    "damping_lambda_m": (0.002, 0.05),
}
SIM_FAILURE_PENALTY_N = 1.0


@dataclass
class TuningConfig:
    data: str
    split: str = "val"
    episodes: int = 12
    suite: str = "default"
    trials: int = 24
    seed: int = 0
    workers: int = 1
    backend: str = "process"
    over_force_penalty_n: float = 0.5
    ray_address: str | None = None

    def __post_init__(self):
        check_split_name(self.split)
        if self.split == "test":
            raise ValueError("admittance gains are tuned on validation (or train) episodes, never on 'test'")
        if self.trials < 0 or self.episodes < 1:
            raise ValueError("trials must be ≥ 0 and episodes ≥ 1")
        if self.over_force_penalty_n < 0:
            raise ValueError("over_force_penalty_n must be ≥ 0")
        ParallelConfig(self.backend, self.workers, self.ray_address)  # validates backend, workers, ray_address


def sample_gains(rng: np.random.Generator, base: AdmittanceGains = AdmittanceGains()) -> AdmittanceGains:
    """One log-uniform draw from ``SEARCH_SPACE`` (other fields from ``base``)."""
    values = {name: float(np.exp(rng.uniform(np.log(lo), np.log(hi)))) for name, (lo, hi) in SEARCH_SPACE.items()}
    return AdmittanceGains(**{**base.to_dict(), **values})


def objective(summary: dict, over_force_penalty_n: float) -> float:
    """E_F + penalty · over-force rate + 1 N · sim-failure rate (N); inf when no episode completed."""
    if summary["completed"] == 0:
        return float("inf")
    over_rate = summary["over_force"] / summary["completed"]
    fail_rate = summary["sim_failed"] / summary["episodes"]
    return float(summary["e_f_n"] + over_force_penalty_n * over_rate + SIM_FAILURE_PENALTY_N * fail_rate)


def tune_admittance(config: TuningConfig, progress: bool = True) -> dict:
    """Random search; returns {"gains", "best", "trials", "config", "episodes"}."""
    rng = np.random.default_rng([config.seed, 31])
    candidates = [AdmittanceGains()] + [sample_gains(rng) for _ in range(config.trials)]
    trials = []
    for k, gains in enumerate(tqdm(candidates, desc="tune", unit="trial", disable=not progress)):
        results = evaluate(EvalConfig(data=config.data, controllers=("admittance",), split=config.split,
                                      episodes=config.episodes, suite=config.suite, seed=config.seed,
                                      admittance_gains=gains.to_dict(), workers=config.workers,
                                      backend=config.backend, ray_address=config.ray_address), progress=False)
        summary = results["controllers"]["admittance"]
        trials.append({"trial": k, "gains": gains.to_dict(), "objective": objective(summary, config.over_force_penalty_n),
                       "e_f_n": summary["e_f_n"],
                       "over_force_rate": summary["over_force"] / max(summary["completed"], 1),
                       "sim_failed": summary["sim_failed"],
                       "force_safe_success_rate": summary["force_safe_success_rate"]})
        episodes = results["dataset"]["evaluated_episodes"]
    best = min(trials, key=lambda t: (t["objective"], t["trial"]))
    return {"gains": best["gains"], "best": best, "trials": trials, "config": asdict(config),
            "episodes": len(episodes), "episode_indices": episodes,
            "method": "random search (log-uniform) over SEARCH_SPACE; objective = E_F + penalty * over-force rate "
                      "+ 1 N * sim-failure rate", "search_space": {k: list(v) for k, v in SEARCH_SPACE.items()}}


def write_tuning_result(result: dict, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=1))
    return path
