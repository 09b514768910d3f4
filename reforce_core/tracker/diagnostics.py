"""How strongly does a trained tracker answer a force error, next to the demonstrator it imitates?

``force_gain_report`` takes clean (un-augmented) samples of a split, keeps the
states where a finger is in force regulation (the demonstrator's gain is
nonzero: it engaged) and its force target F* is at least ``min_force_n``,
raises that finger's measured force by ``probe_n`` and measures the change of
the policy's mean flexion update. Its negative per newton is the policy's
implied force gain (rad/N per control step), to compare with the
demonstrator's g·dt on the same states. A cloned policy whose gain is well
below the demonstrator's corrects force errors too slowly in closed loop.

``reforce tracker-gain --data DIR --checkpoint CKPT`` prints the table.
"""
from __future__ import annotations

import numpy as np

from reforce_core.tracker.config import SampleConfig
from reforce_core.tracker.samples import SampleBuilder, demonstrator_force_gain_step


def force_gain_report(reader, tracker, split: str = "val", episodes: int = 60, probe_n: float = 0.1,
                      min_force_n: float = 0.1) -> dict:
    """Per finger: samples, the policy's median and mean implied gain and the demonstrator's mean
    gain (rad/N per control step) on the same states. See the module docstring."""
    spec = tracker.hand_spec
    builder = SampleBuilder(spec, SampleConfig())
    inputs, gains = [], []
    for index in reader.episode_indices(split)[:episodes]:
        record = reader.read_episode(index)
        if record.failed:
            continue
        samples = builder.build(record, None, augment=False)
        if samples is None:
            continue
        inputs.append(samples)
        gains.append(demonstrator_force_gain_step(record, spec)[:-1])
    if not inputs:
        raise ValueError(f"no usable '{split}' episodes to measure the force gain on")
    batch = inputs[0].concatenate(inputs)
    gain = np.concatenate(gains)
    base = tracker.predict_update(batch.q_obs, batch.force, batch.q_star, batch.force_star)
    rows = {}
    for finger, name in enumerate(spec.finger_names):
        flexion = spec.finger_flexion_joints(finger)
        regulating = (gain[:, finger] > 0) & (batch.force_star[:, finger] >= min_force_n)
        if not flexion or not regulating.any():
            rows[name] = {"samples": int(regulating.sum())}
            continue
        probed = batch.force.copy()
        probed[:, finger] += probe_n
        update = tracker.predict_update(batch.q_obs, probed, batch.q_star, batch.force_star)
        implied = -(update[:, flexion].mean(axis=1) - base[:, flexion].mean(axis=1)) / probe_n
        rows[name] = {"samples": int(regulating.sum()),
                      "policy_median_rad_per_n_step": float(np.median(implied[regulating])),
                      "policy_mean_rad_per_n_step": float(implied[regulating].mean()),
                      "demonstrator_mean_rad_per_n_step": float(gain[regulating, finger].mean())}
    return {"split": split, "episodes": len(inputs), "probe_n": probe_n, "fingers": rows}


def format_gain_report(report: dict) -> str:
    lines = [f"implied force gain (rad/N per control step), {report['episodes']} '{report['split']}' episodes, "
             f"probe +{report['probe_n']} N",
             f"{'finger':8s} {'samples':>8s} {'policy median':>14s} {'policy mean':>12s} {'demonstrator':>13s} "
             f"{'ratio':>6s}"]
    for name, row in report["fingers"].items():
        if "policy_mean_rad_per_n_step" not in row:
            lines.append(f"{name:8s} {row['samples']:8d} {'—':>14s}")
            continue
        ratio = row["policy_mean_rad_per_n_step"] / row["demonstrator_mean_rad_per_n_step"]
        lines.append(f"{name:8s} {row['samples']:8d} {row['policy_median_rad_per_n_step']:14.5f} "
                     f"{row['policy_mean_rad_per_n_step']:12.5f} {row['demonstrator_mean_rad_per_n_step']:13.5f} "
                     f"{ratio:6.2f}")
    return "\n".join(lines)
