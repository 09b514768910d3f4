"""Benchmark of the ReForce tracker: control-step latency, batched throughput, training speed and memory.

Prints human-readable lines, then exactly one JSON line of figures. Every
ratio compares against a baseline measured in the same run:

- single-step latency of ``ReForceTracker.step`` (input checks, feature
  transform, fused forward pass, clip) against a bare numpy forward pass of
  the same weights on an already standardised input, timed interleaved so
  both see the same machine load: p50, p99 and ``p99_ratio_to_numpy``
  (goal ≤ 3), by wall clock; the same figures by thread CPU time
  (``cpu_*``, ``p99_ratio_to_numpy_cpu_time``), which descheduling on a
  shared machine does not inflate; ``load_average_1min`` says how shared it was;
- ``step_batch`` throughput at batch 1 and 1024 (episode-steps per second);
- training samples per second and peak RSS of a training process for two
  dataset sizes (each in its own subprocess, datasets on disk via
  ``write_dataset``): the shuffle buffer bounds memory, so it stays flat.

Usage: ``.venv/bin/python bench/tracker_step.py [--steps 5000] [--small 150 --large 600]``
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

EPISODE_STEPS = 100


def synthetic_episode(hand, episode_index: int, n_steps: int):
    """A closing grasp: contacting fingers stop at the surface (q_obs) while q_cmd keeps going."""
    from reforce_core.data.episode import EpisodeRecord
    from reforce_core.data.splits import split_of_family

    rng = np.random.default_rng(episode_index)
    span = hand.upper - hand.lower
    start = hand.lower + 0.1 * span
    goal = hand.lower + rng.uniform(0.3, 0.8, size=hand.n_joints) * span
    q_cmd = start + np.clip(np.linspace(-0.2, 1.2, n_steps), 0, 1)[:, None] * (goal - start)
    stopped = (rng.random(hand.n_fingers) < 0.6)[hand.joint_finger] & hand.flexion_mask
    contact = start + rng.uniform(0.4, 0.9, size=hand.n_joints) * (goal - start)
    q_obs = np.where(stopped, np.minimum(q_cmd, contact), q_cmd) + rng.normal(0, 0.002, (n_steps, hand.n_joints))
    penetration = np.maximum(q_cmd - q_obs, 0) * stopped
    force_true = 8.0 * np.stack([penetration[:, list(j)].sum(1) for j in hand.finger_joint_indices], axis=1)
    pose = np.tile([0, 0, 0.1, 1, 0, 0, 0], (n_steps, 1)).astype(float)
    return EpisodeRecord(episode_index=episode_index, family_index=episode_index, seed=episode_index,
                         split=split_of_family(episode_index, 0), control_rate_hz=50.0, q_obs=q_obs, q_cmd=q_cmd,
                         force=np.maximum(force_true + rng.normal(0, 0.02, force_true.shape), 0),
                         force_true=force_true, palm_pose=pose, object_pose=pose.copy(),
                         phase=np.zeros(n_steps, dtype=np.int64))


def write_synthetic_dataset(path: Path, n_episodes: int) -> int:
    """Write ``n_episodes`` on disk; returns the number of training samples (train split)."""
    from reforce_core.data.storage import write_dataset
    from reforce_core.hand import load_hand_spec

    hand = load_hand_spec()
    records = [synthetic_episode(hand, i, EPISODE_STEPS) for i in range(n_episodes)]
    write_dataset(path, records, shard_size=64, hand_spec=hand)
    return sum(r.n_steps - 1 for r in records if r.split == "train")


def bench_config(steps_per_epoch: int):
    from reforce_core.tracker.config import TrainConfig

    return TrainConfig(epochs=1, steps_per_epoch=steps_per_epoch, batch_size=1024, shuffle_buffer_samples=16384,
                       val_max_samples=4096, val_batch_size=4096, seed=0)


def measure_training(data_dir: str, run_dir: str, steps_per_epoch: int) -> None:
    """Child process: train from ``data_dir``; print one JSON line with samples/s and peak RSS."""
    import torch

    from reforce_core.data.storage import DatasetReader
    from reforce_core.tracker.train import train_tracker

    torch.set_num_threads(1)
    result = train_tracker(DatasetReader(data_dir), run_dir, bench_config(steps_per_epoch), progress=False)
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({"samples_per_s": result.history["samples_per_s"][-1], "peak_rss_mb": peak_kb / 1024,
                      "checkpoint": str(result.final_checkpoint)}))


def run_child(data_dir: Path, run_dir: Path, steps_per_epoch: int) -> dict:
    out = subprocess.run([sys.executable, __file__, "--child-train", str(data_dir), str(run_dir),
                          str(steps_per_epoch)], check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def percentiles_us(samples_ns: np.ndarray) -> tuple[float, float]:
    return float(np.percentile(samples_ns, 50) / 1e3), float(np.percentile(samples_ns, 99) / 1e3)


def bench_latency(checkpoint: str, n_steps: int) -> dict:
    from reforce_core.tracker.runtime import ReForceTracker

    tracker = ReForceTracker.from_checkpoint(checkpoint)
    hand = tracker.hand_spec
    rng = np.random.default_rng(0)
    n_inputs = 64
    q = hand.lower + rng.uniform(0, 1, (n_inputs, hand.n_joints)) * (hand.upper - hand.lower)
    q_ref = np.clip(q + rng.normal(0, 0.05, q.shape), hand.lower, hand.upper)
    force = np.maximum(rng.normal(0.3, 0.4, (n_inputs, hand.n_fingers)), 0)
    force_ref = np.maximum(rng.normal(0.5, 0.4, (n_inputs, hand.n_fingers)), 0)
    # The command and the past reference too, for variants that take them (others ignore them).
    q_ref_past = np.clip(q_ref - 0.02, hand.lower, hand.upper)
    standardised = tracker.normalizer.features(tracker.input_variant, q, force, q_ref, force_ref, q_cmd=q,
                                               q_ref_past=q_ref_past, force_ref_past=force_ref)
    bare_forward = tracker.policy  # the same weights, taking standardised features
    tracker.reset(q[0])
    wall = {"step": np.empty(n_steps, dtype=np.int64), "bare": np.empty(n_steps, dtype=np.int64)}
    cpu = {"step": np.empty(n_steps, dtype=np.int64), "bare": np.empty(n_steps, dtype=np.int64)}
    clock, cpu_clock = time.perf_counter_ns, time.thread_time_ns
    for timer, store in ((clock, wall), (cpu_clock, cpu)):
        for i in range(-500, n_steps):  # 500 warm-up steps; step and bare forward interleaved
            k = i % n_inputs
            t0 = timer()
            tracker.step(q[k], force[k], q_ref[k], force_ref[k])
            t1 = timer()
            bare_forward(standardised[k])
            t2 = timer()
            if i >= 0:
                store["step"][i], store["bare"][i] = t1 - t0, t2 - t1
    step_p50, step_p99 = percentiles_us(wall["step"])
    bare_p50, bare_p99 = percentiles_us(wall["bare"])
    cpu_step_p50, cpu_step_p99 = percentiles_us(cpu["step"])
    cpu_bare_p50, cpu_bare_p99 = percentiles_us(cpu["bare"])

    throughput = {}
    for batch in (1, 1024):
        rows = rng.integers(0, n_inputs, size=batch)
        args = (q[rows], force[rows], q_ref[rows], force_ref[rows], q[rows], q_ref_past[rows], force_ref[rows])
        repeats = 2000 if batch == 1 else 50
        tracker.step_batch(*args)
        t0 = time.perf_counter()
        for _ in range(repeats):
            tracker.step_batch(*args)
        throughput[batch] = batch * repeats / (time.perf_counter() - t0)
    return {"step_p50_us": step_p50, "step_p99_us": step_p99, "numpy_forward_p50_us": bare_p50,
            "numpy_forward_p99_us": bare_p99, "p99_ratio_to_numpy": step_p99 / bare_p99,
            "p50_ratio_to_numpy": step_p50 / bare_p50, "latency_steps": n_steps,
            "cpu_step_p50_us": cpu_step_p50, "cpu_step_p99_us": cpu_step_p99,
            "cpu_numpy_forward_p50_us": cpu_bare_p50, "cpu_numpy_forward_p99_us": cpu_bare_p99,
            "p99_ratio_to_numpy_cpu_time": cpu_step_p99 / cpu_bare_p99,
            "batch1_steps_per_s": throughput[1], "batch1024_steps_per_s": throughput[1024]}


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--child-train":
        measure_training(sys.argv[2], sys.argv[3], int(sys.argv[4]))
        return 0
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000, help="single steps timed (default 5000)")
    parser.add_argument("--small", type=int, default=150, help="episodes of the small dataset (default 150)")
    parser.add_argument("--large", type=int, default=600, help="episodes of the large dataset (default 600)")
    parser.add_argument("--train-steps", type=int, default=60, help="optimizer steps per training run (default 60)")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="tracker_bench_") as tmp:
        tmp = Path(tmp)
        training = {}
        for label, episodes in (("small", args.small), ("large", args.large)):
            samples = write_synthetic_dataset(tmp / f"data_{label}", episodes)
            training[label] = {"episodes": episodes, "train_samples": samples,
                               **run_child(tmp / f"data_{label}", tmp / f"run_{label}", args.train_steps)}
            print(f"training on {episodes} episodes ({samples} train samples): "
                  f"{training[label]['samples_per_s']:.0f} samples/s, peak RSS {training[label]['peak_rss_mb']:.0f} MB")
        latency = bench_latency(training["small"]["checkpoint"], args.steps)
    print(f"single step: p50 {latency['step_p50_us']:.1f} us, p99 {latency['step_p99_us']:.1f} us; bare numpy "
          f"forward: p50 {latency['numpy_forward_p50_us']:.1f} us, p99 {latency['numpy_forward_p99_us']:.1f} us; "
          f"p99 ratio {latency['p99_ratio_to_numpy']:.2f} (goal <= 3)")
    print(f"step_batch: {latency['batch1_steps_per_s']:.0f} steps/s at batch 1, "
          f"{latency['batch1024_steps_per_s']:.0f} steps/s at batch 1024")
    figures = {
        **latency,
        "load_average_1min": os.getloadavg()[0],
        "train_samples_per_s": training["large"]["samples_per_s"],
        "train_batch_size": 1024,
        "train_shuffle_buffer_samples": bench_config(1).shuffle_buffer_samples,
        "train_dataset_samples_small": training["small"]["train_samples"],
        "train_dataset_samples_large": training["large"]["train_samples"],
        "train_peak_rss_mb_small": training["small"]["peak_rss_mb"],
        "train_peak_rss_mb_large": training["large"]["peak_rss_mb"],
        "train_rss_ratio_large_to_small": training["large"]["peak_rss_mb"] / training["small"]["peak_rss_mb"],
    }
    print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in figures.items()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
