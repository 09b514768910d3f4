"""``reforce make-human-bag``: a generated episode -> what a glove-wearing operator would have recorded.

    reforce make-human-bag --out bags/cylinder_human                       # generator episode 45, seed 0
    reforce make-human-bag --data datasets/d1 --split test --episode 123 --out bags/ep123_human

writes, in the new folder ``--out``:

- the human bag (rosbag2, mcap): ``/manus/skeleton`` (PoseArray, 25 nodes, glove frame, 90 Hz,
  header stamp = record time) and ``/human/fsr_counts`` (Int32MultiArray, raw ADC counts, 100 Hz),
  from ``reforce_core.human.synthetic_operator`` (the model is documented there);
- ``scene.json``: the episode's world and the demonstration's forces (as the reference bags carry),
  with the synthetic operator's config under ``source``;
- ``fsr_calibration.yaml``: the FSRs' counts -> N calibration, fitted with
  ``reforce_core.human.fsr_calibration.fit_pairs`` on (counts, known load) pairs recorded from the
  same sensors on a load staircase up and down (``fsr_calibration_pairs.csv``, in the layout that
  ``reforce calibrate-fsr --pairs`` reads);
- ``retarget.yaml``: the retargeting config with this operator's hand-scale calibration (from
  their flat hand), for retarget_node.

This lives in reforce_ros because it writes bags through the wire contract (reforce_msgs_py).
"""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from reforce_core.data.scenes import scene_from_episode
from reforce_core.hand.spec import load_hand_spec
from reforce_core.sim.scene_file import SCENE_FILE

BAG_START_NS = 1_797_379_200 * 1_000_000_000
"""Record time of a made bag's first glove sample: 2026-12-16 00:00:00 UTC (a fixed date, so bags are
reproducible byte for byte)."""
DEFAULT_EPISODE_INDEX = 45      # the held-out cylinder of bags/cylinder_offset
DEFAULT_EPISODE_SEED = 0
DEFAULT_RETARGET_CONFIG = "config/retarget/xhand_right.yaml"
CALIBRATION_FILE = "fsr_calibration.yaml"
CALIBRATION_PAIRS_FILE = "fsr_calibration_pairs.csv"
RETARGET_FILE = "retarget.yaml"


def load_episode(data: str | None, split: str | None, episode_index: int, episode_seed: int, spec):
    """(record, generator config, source dict): from a dataset folder, else generated afresh."""
    from reforce_core.data.generator import GeneratorConfig, generate_episode

    if data:
        from reforce_core.data.storage import DatasetReader

        reader = DatasetReader(data)
        info = reader.episode_info(episode_index)
        if split is not None and info["split"] != split:
            raise ValueError(f"episode {episode_index} of {data} is in the {info['split']} split, not {split}")
        record = reader.read_episode(episode_index)
        config = GeneratorConfig.from_dict(reader.meta["generator_config"]) if reader.meta.get("generator_config") \
            else GeneratorConfig()
        source = {"dataset": str(data), "episode_index": int(episode_index), "split": record.split}
    else:
        config = GeneratorConfig()
        record = generate_episode(config, episode_index, episode_seed, spec)
        if split is not None and record.split != split:
            raise ValueError(f"generator episode {episode_index} (seed {episode_seed}) is in the {record.split} "
                             f"split, not {split}")
        source = {"generator": "reforce_core.data.generator", "generator_config": "GeneratorConfig()",
                  "episode_index": int(episode_index), "base_seed": int(episode_seed), "split": record.split}
    if record.failed:
        raise ValueError(f"episode {episode_index} failed in generation: {record.failure_reason}")
    return record, config, source


def operator_retarget_config(retarget_config: str, hand, spec):
    """The retargeting config at ``retarget_config`` calibrated for an operator's hand (a ``HumanHandModel``):
    their flat hand (every joint at 0) sets the retargeter's per-finger scale."""
    from reforce_core.retarget.config import RetargetConfig
    from reforce_core.retarget.robot_keypoints import robot_keypoints

    retargeting = RetargetConfig.from_yaml(retarget_config)
    flat_robot = robot_keypoints(spec, spec.clip(np.zeros(spec.n_joints)))
    scale = retargeting.build(spec).calibrate_hand_scale(hand.human_keypoints(flat_robot, flat_robot))
    return replace(retargeting, finger_scaling=tuple(float(s) for s in scale))


def make_human_bag(out, *, data: str | None = None, split: str | None = None,
                   episode_index: int = DEFAULT_EPISODE_INDEX, episode_seed: int = DEFAULT_EPISODE_SEED,
                   operator_seed: int | None = None, retarget_config: str = DEFAULT_RETARGET_CONFIG,
                   spec=None) -> dict:
    """Write the human bag and its side files at ``out`` (see the module docstring); return a summary."""
    from reforce_core.human.fsr_calibration import FsrPairs, fit_pairs, write_pairs_csv
    from reforce_core.human.fsr_sensor_model import calibration_pairs
    from reforce_core.human.glove_skeleton import GloveSkeletonConfig, keypoints_to_skeleton
    from reforce_core.human.synthetic_operator import SyntheticOperatorConfig, operator_sensor, synthesise_operator
    from reforce_core.retarget.robot_keypoints import robot_keypoints
    from reforce_msgs_py.human_bags import write_human_bag

    spec = spec or load_hand_spec()
    out = Path(out)
    if out.exists():
        raise FileExistsError(f"{out} exists; choose a new bag directory")
    record, generator_config, source = load_episode(data, split, episode_index, episode_seed, spec)
    seed = int(record.episode_index if operator_seed is None else operator_seed)
    config = SyntheticOperatorConfig(seed=seed)
    glove = GloveSkeletonConfig()
    streams = synthesise_operator(record.q_cmd, record.force, record.control_rate_hz, spec, robot_keypoints,
                                  lambda kp: keypoints_to_skeleton(kp, glove), config)
    to_ns = np.vectorize(lambda t: BAG_START_NS + int(round(t * 1e9)), otypes=[np.int64])
    write_human_bag(out, to_ns(streams.skeleton_t_s), streams.skeleton_m, to_ns(streams.fsr_t_s),
                    streams.fsr_counts, spec)

    # The same sensors on a calibration rig (known loads up and down), then the fit fsr_node loads.
    counts, loads = calibration_pairs(operator_sensor(spec, config))
    loading = np.arange(loads.size) <= int(np.argmax(loads))          # the staircase goes up, then down
    pairs = {name: FsrPairs(counts[:, i].astype(float), loads, loading) for i, name in enumerate(spec.finger_names)}
    write_pairs_csv(out / CALIBRATION_PAIRS_FILE, pairs)
    calibration, fits = fit_pairs(pairs, spec.finger_names)
    calibration.to_yaml(out / CALIBRATION_FILE)

    retargeting = operator_retarget_config(retarget_config, config.hand, spec)
    retargeting.to_yaml(out / RETARGET_FILE)

    source = {**source, "human_bag": "reforce_core.human.synthetic_operator", "operator": config.to_dict(),
              "demonstration_joints": "q_cmd", "demonstration_force": "force (measured)",
              "bag_start_ns": BAG_START_NS, "glove_skeleton_config": "GloveSkeletonConfig()",
              "fsr_calibration": CALIBRATION_FILE, "retarget_config": RETARGET_FILE}
    scene = scene_from_episode(record, spec, generator_config, source)
    scene.write(out / SCENE_FILE)
    return {"out": str(out), "episode_index": int(record.episode_index), "split": record.split,
            "skeletons": int(streams.skeleton_t_s.size), "fsr_samples": int(streams.fsr_t_s.size),
            "duration_s": float(streams.skeleton_t_s[-1]), "finger_scaling": list(retargeting.finger_scaling),
            "fsr_fit_rms_n": [round(fit.rms_residual_n, 4) for fit in fits],
            "size_kb": sum(p.stat().st_size for p in out.rglob("*") if p.is_file()) / 1024}


def _command(args) -> int:
    summary = make_human_bag(args.out, data=args.data, split=args.split, episode_index=args.episode,
                             episode_seed=args.episode_seed, operator_seed=args.operator_seed,
                             retarget_config=args.retarget_config)
    print(f"wrote {summary['out']}: episode {summary['episode_index']} ({summary['split']} split), "
          f"{summary['skeletons']} glove skeletons at 90 Hz, {summary['fsr_samples']} FSR samples at 100 Hz, "
          f"{summary['duration_s']:.2f} s, {summary['size_kb']:.0f} kB; operator hand scale "
          f"{json.dumps([round(s, 3) for s in summary['finger_scaling']])}, FSR fit RMS (N) "
          f"{summary['fsr_fit_rms_n']}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("make-human-bag", help="write a human bag (glove skeleton + raw FSR counts) from an episode",
                       description="The synthetic operator: a generated episode's motion on a human hand through "
                                   "the glove (25-node skeleton, noise, latency, 90 Hz) and its fingertip forces "
                                   "through FSRs (counts, 100 Hz), as an mcap bag with scene.json, the FSR "
                                   "calibration YAML and the operator's retargeting config.")
    p.add_argument("--out", required=True, help="new bag directory, e.g. bags/cylinder_human")
    p.add_argument("--data", default=None, help="dataset folder to take the episode from (default: generate it)")
    p.add_argument("--split", default=None, choices=("train", "val", "test"),
                   help="the split the episode must be in (checked)")
    p.add_argument("--episode", type=int, default=DEFAULT_EPISODE_INDEX,
                   help=f"episode index (default {DEFAULT_EPISODE_INDEX}: the held-out cylinder of bags/cylinder_offset)")
    p.add_argument("--episode-seed", type=int, default=DEFAULT_EPISODE_SEED,
                   help="generator base seed without --data (default 0)")
    p.add_argument("--operator-seed", type=int, default=None,
                   help="seed of glove noise and FSR sensors (default: the episode index)")
    p.add_argument("--retarget-config", default=DEFAULT_RETARGET_CONFIG,
                   help=f"retargeting config to calibrate for this operator (default {DEFAULT_RETARGET_CONFIG})")
    p.set_defaults(func=_command)
