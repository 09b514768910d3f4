"""Benchmark of the kinematic retargeter against dex-retargeting, the reference open-source one.

Both retarget the same frames onto the same URDF (models/xhand_right.urdf) with the same
objective: the five wrist-to-fingertip vectors, the human vectors times one scale. The frames are a
human-like trajectory: smooth random joint motion of the robot (sums of slow sinusoids, 100 Hz)
-> the robot's own 21 keypoints, shrunk by the scale (a smaller human hand) plus 1 mm of glove
noise. dex-retargeting gets the same vectors rotated into the URDF root frame ``base_link``, where
its optimiser computes task-minus-origin vectors; ours takes them in the hand frame.

Figures (one run, frames timed interleaved so both see the same machine load):

- latency per frame, p50 and p99, by wall clock and by thread CPU time (``cpu_*``), which
  descheduling on a shared machine does not inflate; ``load_average_1min`` says how shared it was
  and ``*_descheduled_fraction`` how many frames the OS interrupted for over 1 ms (once that passes
  1 %, the wall-clock p99 measures the scheduler, not the retargeter);
- the objective residual each reaches, evaluated by ONE function on both outputs: the mean over
  frames and fingers of |v_robot(q) - scale * v_human| (mm), with the robot vectors from Pinocchio
  forward kinematics of the URDF;
- how far outside the joint limits each output goes (dex-retargeting's optimiser allows 1e-3 rad);
- ratios: ``p50_speedup_vs_dex_retargeting`` (goal >= 10), ``p99_speedup_vs_dex_retargeting``
  (goal >= 5) and ``residual_ratio_vs_dex_retargeting`` (ours / theirs, goal <= 1).

dex-retargeting is installed for this benchmark only, into the running interpreter, without letting
pip touch torch or numpy: ``pip install --no-deps dex-retargeting==0.5.0 nlopt pytransform3d`` (the
modules used here need only those besides torch and pin; its URDF loader, which would need lxml,
anytree and six, is not used). The script does this itself when the import fails, and says so.

Usage: ``.venv/bin/python bench/retarget.py [--frames 1000] [--scale 1.2] [--noise-mm 1.0] [--plot retarget.png]``
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from reforce_core.hand import load_hand_spec  # noqa: E402
from reforce_core.retarget.config import RetargetConfig  # noqa: E402
from reforce_core.retarget.keypoints import FINGERTIPS, WRIST  # noqa: E402
from reforce_core.retarget.robot_keypoints import keypoint_model  # noqa: E402

DEX_RETARGETING_PACKAGES = ("dex-retargeting==0.5.0", "nlopt==2.11.0", "pytransform3d==3.17.0")


def import_dex_retargeting():
    """Import dex-retargeting's optimiser pieces, installing them (no dependencies) on first use."""
    try:
        from dex_retargeting.optimizer import VectorOptimizer
        from dex_retargeting.robot_wrapper import RobotWrapper
        from dex_retargeting.seq_retarget import SeqRetargeting
    except ImportError as err:
        command = [sys.executable, "-m", "pip", "install", "--no-deps", *DEX_RETARGETING_PACKAGES]
        print(f"dex-retargeting not importable ({err}); installing for this benchmark: {' '.join(command)}",
              flush=True)
        subprocess.run(command, check=True)
        from dex_retargeting.optimizer import VectorOptimizer
        from dex_retargeting.robot_wrapper import RobotWrapper
        from dex_retargeting.seq_retarget import SeqRetargeting
    return VectorOptimizer, RobotWrapper, SeqRetargeting


def human_like_trajectory(spec, frames: int, rate_hz: float, scale: float, noise_m: float, seed: int):
    """Keypoints ``[frames, 21, 3]`` (m, hand frame) of a smooth random hand motion: per joint a sum
    of three sinusoids (0.05-0.6 Hz) spanning most of its range, through the robot's keypoints,
    divided by ``scale`` and with Gaussian noise ``noise_m`` on every point but the wrist."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / rate_hz
    frequency = rng.uniform(0.05, 0.6, size=(3, spec.n_joints))
    phase = rng.uniform(0, 2 * np.pi, size=(3, spec.n_joints))
    wave = np.sin(2 * np.pi * frequency[None] * t[:, None, None] + phase[None]).sum(1) / 3.0     # [-1, 1]
    middle, half_span = 0.5 * (spec.upper + spec.lower), 0.5 * (spec.upper - spec.lower)
    q = middle + 0.9 * half_span * wave
    model = keypoint_model(spec)
    keypoints = model.keypoints(q) / scale
    keypoints[:, 1:] += rng.normal(0.0, noise_m, size=keypoints[:, 1:].shape)
    return q, keypoints


def vector_residual_m(spec, q: np.ndarray, keypoints: np.ndarray, scale: float) -> np.ndarray:
    """Per frame, the mean over fingers of |v_robot(q) - scale * v_human| (m), wrist-to-tip vectors."""
    model = keypoint_model(spec)
    tips = list(FINGERTIPS)
    robot = model.keypoints(q)
    robot_vectors = robot[:, tips] - robot[:, [WRIST]]
    human_vectors = keypoints[:, tips] - keypoints[:, [WRIST]]
    return np.linalg.norm(robot_vectors - scale * human_vectors, axis=-1).mean(-1)


def descheduled_fraction(wall_s: list[float], cpu_s: list[float], threshold_s: float = 1e-3) -> float:
    """Fraction of frames whose wall time exceeds their thread CPU time by more than ``threshold_s``."""
    return float(np.mean(np.asarray(wall_s) - np.asarray(cpu_s) > threshold_s))


def percentiles_us(seconds: list[float]) -> tuple[float, float]:
    values = np.asarray(seconds) * 1e6
    return float(np.percentile(values, 50)), float(np.percentile(values, 99))


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=1000, help="frames of the trajectory (default 1000)")
    parser.add_argument("--rate-hz", type=float, default=100.0, help="frame rate of the trajectory, Hz")
    parser.add_argument("--scale", type=float, default=1.2, help="robot/human hand scale, both retargeters")
    parser.add_argument("--noise-mm", type=float, default=1.0, help="glove noise on each keypoint, mm")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--plot", type=str, default=None,
                        help="write a PNG of both latency distributions and residuals per frame to this path")
    args = parser.parse_args(argv)

    VectorOptimizer, RobotWrapper, SeqRetargeting = import_dex_retargeting()
    spec = load_hand_spec()
    _, keypoints = human_like_trajectory(spec, args.frames, args.rate_hz, args.scale, args.noise_mm * 1e-3,
                                         args.seed)
    tips = list(FINGERTIPS)
    palm_rotation = keypoint_model(spec).palm_rotation
    # dex-retargeting: the same vectors, in base_link (its optimiser's frame), its own scaling.
    dex_vectors = ((keypoints[:, tips] - keypoints[:, [WRIST]]) @ palm_rotation.T).astype(np.float32)

    ours = RetargetConfig(objective="vector", finger_scaling=(args.scale,) * spec.n_fingers).build(spec)
    robot = RobotWrapper(str(spec.urdf_path))
    optimizer = VectorOptimizer(robot, list(spec.joint_names), [spec.palm_frame] * spec.n_fingers,
                                list(spec.tip_frames), np.array([[WRIST] * spec.n_fingers, tips]),
                                scaling=args.scale)
    dex = SeqRetargeting(optimizer, has_joint_limits=True)

    q_ours = np.empty((args.frames, spec.n_joints))
    q_dex = np.empty((args.frames, spec.n_joints))
    wall = {"ours": [], "dex": []}
    cpu = {"ours": [], "dex": []}
    iterations = []
    for i in range(args.frames):
        w0, c0 = time.perf_counter(), time.thread_time()
        q_ours[i] = ours.retarget(keypoints[i])
        w1, c1 = time.perf_counter(), time.thread_time()
        robot_qpos = dex.retarget(dex_vectors[i])                # Pinocchio's joint order
        w2, c2 = time.perf_counter(), time.thread_time()
        wall["ours"].append(w1 - w0)
        wall["dex"].append(w2 - w1)
        cpu["ours"].append(c1 - c0)
        cpu["dex"].append(c2 - c1)
        q_dex[i] = robot_qpos[optimizer.idx_pin2target]         # -> HandSpec order
        iterations.append(ours.last_iterations)

    residual_ours = vector_residual_m(spec, q_ours, keypoints, args.scale)
    residual_dex = vector_residual_m(spec, q_dex, keypoints, args.scale)
    p50_ours, p99_ours = percentiles_us(wall["ours"])
    p50_dex, p99_dex = percentiles_us(wall["dex"])
    cpu_p50_ours, cpu_p99_ours = percentiles_us(cpu["ours"])
    cpu_p50_dex, cpu_p99_dex = percentiles_us(cpu["dex"])

    def limit_violation(q):
        return float(np.max(np.maximum(spec.lower - q, 0) + np.maximum(q - spec.upper, 0)))

    figures = {
        "bench": "retarget",
        "frames": args.frames,
        "scale": args.scale,
        "noise_mm": args.noise_mm,
        "ours_p50_us": round(p50_ours, 1),
        "ours_p99_us": round(p99_ours, 1),
        "dex_retargeting_p50_us": round(p50_dex, 1),
        "dex_retargeting_p99_us": round(p99_dex, 1),
        "p50_speedup_vs_dex_retargeting": round(p50_dex / p50_ours, 2),
        "p99_speedup_vs_dex_retargeting": round(p99_dex / p99_ours, 2),
        "cpu_ours_p50_us": round(cpu_p50_ours, 1),
        "cpu_ours_p99_us": round(cpu_p99_ours, 1),
        "cpu_dex_retargeting_p50_us": round(cpu_p50_dex, 1),
        "cpu_dex_retargeting_p99_us": round(cpu_p99_dex, 1),
        "cpu_p50_speedup_vs_dex_retargeting": round(cpu_p50_dex / max(cpu_p50_ours, 1e-3), 2),
        "cpu_p99_speedup_vs_dex_retargeting": round(cpu_p99_dex / max(cpu_p99_ours, 1e-3), 2),
        "ours_residual_mm": round(float(residual_ours.mean()) * 1e3, 4),
        "dex_retargeting_residual_mm": round(float(residual_dex.mean()) * 1e3, 4),
        "residual_ratio_vs_dex_retargeting": round(float(residual_ours.mean() / residual_dex.mean()), 4),
        "ours_iterations_mean": round(float(np.mean(iterations)), 2),
        "ours_limit_violation_rad": limit_violation(q_ours),
        "dex_retargeting_limit_violation_rad": limit_violation(q_dex),
        # Frames whose wall time exceeds their CPU time by over 1 ms: the OS ran something else meanwhile.
        "ours_descheduled_fraction": round(descheduled_fraction(wall["ours"], cpu["ours"]), 4),
        "dex_retargeting_descheduled_fraction": round(descheduled_fraction(wall["dex"], cpu["dex"]), 4),
        "load_average_1min": round(os.getloadavg()[0], 2),
    }
    print(f"frames {args.frames}, scale {args.scale}, noise {args.noise_mm} mm, "
          f"load average {figures['load_average_1min']}; frames descheduled > 1 ms: ours "
          f"{figures['ours_descheduled_fraction']:.1%}, dex-retargeting "
          f"{figures['dex_retargeting_descheduled_fraction']:.1%} (wall-clock tails then measure the machine)")
    print(f"ours:            p50 {p50_ours:8.1f} us  p99 {p99_ours:8.1f} us  (cpu p50 {cpu_p50_ours:.1f}, "
          f"p99 {cpu_p99_ours:.1f})  residual {figures['ours_residual_mm']:.4f} mm  "
          f"iterations {figures['ours_iterations_mean']}")
    print(f"dex-retargeting: p50 {p50_dex:8.1f} us  p99 {p99_dex:8.1f} us  (cpu p50 {cpu_p50_dex:.1f}, "
          f"p99 {cpu_p99_dex:.1f})  residual {figures['dex_retargeting_residual_mm']:.4f} mm")
    print(f"speedup p50 {figures['p50_speedup_vs_dex_retargeting']}x (goal >= 10), "
          f"p99 {figures['p99_speedup_vs_dex_retargeting']}x (goal >= 5); residual ratio "
          f"{figures['residual_ratio_vs_dex_retargeting']} (goal <= 1)")
    if args.plot:
        plot(args.plot, wall, cpu, residual_ours, residual_dex)
        print(f"plot: {args.plot}")
    print(json.dumps(figures))
    return figures


def plot(path: str, wall: dict, cpu: dict, residual_ours: np.ndarray, residual_dex: np.ndarray) -> None:
    """Latency distributions (wall and thread CPU time, log scale) and the residual per frame."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (latency_axis, residual_axis) = plt.subplots(1, 2, figsize=(11, 4))
    for name, label, colour in (("ours", "reforce_core.retarget", "tab:blue"), ("dex", "dex-retargeting", "tab:red")):
        for times, style, kind in ((wall[name], "-", "wall"), (cpu[name], "--", "cpu")):
            values = np.sort(np.asarray(times) * 1e6)
            latency_axis.plot(values, np.linspace(0, 1, len(values)), style, color=colour, label=f"{label} ({kind})")
    latency_axis.set_xscale("log")
    latency_axis.set_xlabel("latency per frame (us)")
    latency_axis.set_ylabel("fraction of frames")
    latency_axis.legend(fontsize=8)
    residual_axis.plot(residual_ours * 1e3, color="tab:blue", label="reforce_core.retarget")
    residual_axis.plot(residual_dex * 1e3, color="tab:red", alpha=0.7, label="dex-retargeting")
    residual_axis.set_xlabel("frame")
    residual_axis.set_ylabel("mean |v_robot - s v_human| (mm)")
    residual_axis.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


if __name__ == "__main__":
    main()
