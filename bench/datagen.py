"""Dataset generation throughput, against raw MuJoCo stepping measured in the same run.

Figures (printed, never pass/fail on time):

* ``raw_mj_step_per_s``: ``mujoco.mj_step`` on the generator's own scenes
  (object families synthesised by the generator, built with its HandSim),
  fingers closed on the object so contacts are active, stepped in C
  (``nstep`` chunks) with nothing else going on.
* ``generator_steps_per_s_per_worker``: physics steps the generator executes
  (family synthesis and episodes, counted at ``HandSim.step``) divided by the
  wall time of generating K episodes in this one process.
* ``ratio_to_raw_mj_step`` = generator / raw (goal >= 0.5).
* ``episodes_per_s``: the process pool with ``--workers`` workers writing a
  real dataset of 2N episodes (start-up included);
  ``projected_hours_100k`` = 100 000 episodes at that rate.
* ``peak_rss_mb``: peak resident memory of this process and its children
  (psutil, sampled every 50 ms), for N and 2N episodes: flat memory means
  ``rss_ratio_2n_to_n`` near 1.

Usage: ``python bench/datagen.py [--episodes N] [--workers K]``; the last
line printed is one JSON object.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import threading
import time
from pathlib import Path

import mujoco
import numpy as np
import psutil

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from reforce_core.data.generator import GeneratorConfig, generate_episode, synthesise_family  # noqa: E402
from reforce_core.data.runner import generate_dataset  # noqa: E402
from reforce_core.hand import load_hand_spec  # noqa: E402
from reforce_core.sim.hand_sim import HandSim  # noqa: E402

BASE_SEED = 0
RAW_STEPS_PER_SCENE = 20_000
RAW_CHUNK = 1_000
SQUEEZE_RAD = 0.06          # set-points beyond the contact pose along flexion, so the grasp presses
CLOSE_TIME_S = 0.5          # time to settle onto the object before timing


class PeakRss:
    """Samples the resident memory (MB) of this process plus all its children."""

    def __init__(self, interval_s: float = 0.05):
        self.interval_s = interval_s
        self.peak_mb = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _sample(self) -> float:
        me = psutil.Process()
        total = 0
        for process in [me] + me.children(recursive=True):
            try:
                total += process.memory_info().rss
            except psutil.Error:
                pass
        return total / 2**20

    def _run(self) -> None:
        while not self._stop.is_set():
            self.peak_mb = max(self.peak_mb, self._sample())
            self._stop.wait(self.interval_s)

    def __enter__(self) -> "PeakRss":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()
        self.peak_mb = max(self.peak_mb, self._sample())


def raw_mj_step_rate(config: GeneratorConfig, families: list[int]) -> tuple[float, int]:
    """MuJoCo steps per second (C loop) on the generator's scenes with the grasp closed; and the min contact count."""
    spec = load_hand_spec()
    rates, min_contacts = [], None
    for family_index in families:
        family = synthesise_family(config, family_index, BASE_SEED, spec)
        sim = HandSim(spec, family.obj, family.placement, config.sim_config)
        sim.reset(family.q_open)
        q_press = spec.clip(family.q_contact + SQUEEZE_RAD * spec.flexion_mask)
        for _ in range(int(CLOSE_TIME_S * config.control_rate_hz)):
            sim.step(q_press)
        contacts = int(sim.data.ncon)
        min_contacts = contacts if min_contacts is None else min(min_contacts, contacts)
        model, data = sim.model, sim.data
        mujoco.mj_step(model, data, nstep=RAW_CHUNK)  # warm caches
        start = time.perf_counter()
        for _ in range(RAW_STEPS_PER_SCENE // RAW_CHUNK):
            mujoco.mj_step(model, data, nstep=RAW_CHUNK)
        rates.append(RAW_STEPS_PER_SCENE / (time.perf_counter() - start))
    return float(np.mean(rates)), int(min_contacts)


def generator_step_rate(config: GeneratorConfig, n_episodes: int) -> tuple[float, float, int]:
    """Physics steps per second of the generator in this process, episodes per second, steps counted."""
    counted = {"steps": 0}
    original_step = HandSim.step

    def counting_step(self, q_cmd):
        original_step(self, q_cmd)
        counted["steps"] += self.config.substeps

    HandSim.step = counting_step
    try:
        start = time.perf_counter()
        for episode_index in range(n_episodes):
            generate_episode(config, episode_index, BASE_SEED)
        wall = time.perf_counter() - start
    finally:
        HandSim.step = original_step
    return counted["steps"] / wall, n_episodes / wall, counted["steps"]


def pool_run(config: GeneratorConfig, episodes: int, workers: int, root: Path, shard_size: int) -> dict:
    out = root / f"ds_{episodes}"
    with PeakRss() as rss:
        start = time.perf_counter()
        report = generate_dataset(out, episodes=episodes, base_seed=BASE_SEED, config=config, workers=workers,
                                  shard_size=shard_size, progress=False)
        wall = time.perf_counter() - start
    assert report["episodes_generated"] == episodes
    size_mb = sum(p.stat().st_size for p in (out / "shards").iterdir()) / 2**20
    return {"episodes": episodes, "wall_s": wall, "episodes_per_s": episodes / wall, "peak_rss_mb": rss.peak_mb,
            "disk_mb": size_mb}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=40, help="N: the pool runs N then 2N episodes (default 40)")
    parser.add_argument("--workers", type=int, default=2, help="process pool workers (default 2)")
    parser.add_argument("--single-process-episodes", type=int, default=None,
                        help="K: episodes for the per-worker step rate (default min(N, 20))")
    parser.add_argument("--shard-size", type=int, default=16)
    args = parser.parse_args(argv)
    config = GeneratorConfig()
    k = args.single_process_episodes or min(args.episodes, 20)
    families = sorted({i // config.episodes_per_family for i in range(k)})[:3]

    raw_rate, min_contacts = raw_mj_step_rate(config, families)
    print(f"raw mj_step: {raw_rate:,.0f} steps/s on families {families} (>= {min_contacts} active contacts)")
    gen_rate, gen_eps, gen_steps = generator_step_rate(config, k)
    ratio = gen_rate / raw_rate
    print(f"generator, one process: {gen_rate:,.0f} physics steps/s over {k} episodes ({gen_steps} steps, "
          f"{gen_eps:.2f} episodes/s); ratio to raw mj_step {ratio:.2f}")

    with tempfile.TemporaryDirectory(prefix="reforce-bench-") as tmp:
        small = pool_run(config, args.episodes, args.workers, Path(tmp), args.shard_size)
        large = pool_run(config, 2 * args.episodes, args.workers, Path(tmp), args.shard_size)
    for run in (small, large):
        print(f"pool x{args.workers}: {run['episodes']} episodes in {run['wall_s']:.1f} s = "
              f"{run['episodes_per_s']:.2f} episodes/s, peak RSS {run['peak_rss_mb']:.0f} MB, "
              f"{run['disk_mb']:.1f} MB on disk")
    marginal_time = large["wall_s"] - small["wall_s"]
    marginal_rate = args.episodes / marginal_time if marginal_time > 0 else float("nan")
    episodes_per_s = large["episodes_per_s"]
    rss_ratio = large["peak_rss_mb"] / small["peak_rss_mb"]
    projected_hours = 100_000 / episodes_per_s / 3600
    disk_gb_100k = large["disk_mb"] / large["episodes"] * 100_000 / 1024
    print(f"memory: peak RSS {small['peak_rss_mb']:.0f} MB for {small['episodes']} episodes, "
          f"{large['peak_rss_mb']:.0f} MB for {large['episodes']} (ratio {rss_ratio:.2f}; flat is ~1)")
    print(f"100k episodes: {projected_hours:.1f} h with {args.workers} workers on this machine, "
          f"about {disk_gb_100k:.1f} GB on disk")
    print(json.dumps({
        "ratio_to_raw_mj_step": round(ratio, 3),
        "raw_mj_step_per_s": round(raw_rate),
        "generator_steps_per_s_per_worker": round(gen_rate),
        "episodes_per_s": round(episodes_per_s, 3),
        "episodes_per_s_marginal": round(marginal_rate, 3),
        "workers": args.workers,
        "peak_rss_mb": round(large["peak_rss_mb"], 1),
        "peak_rss_mb_n": round(small["peak_rss_mb"], 1),
        "rss_ratio_2n_to_n": round(rss_ratio, 3),
        "projected_hours_100k": round(projected_hours, 2),
        "disk_gb_100k": round(disk_gb_100k, 2),
        "episodes": args.episodes,
        "cpu_count": psutil.cpu_count(),
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
