"""Scene files (``sim.scene_file.SceneDescription``) made from the generator: the world of a generator
episode, or a fresh grasp of one object family. Lengths m, times s, forces N.
"""
from __future__ import annotations

import numpy as np

from reforce_core.data.generator import LIFT_DURATION_S, GeneratorConfig, synthesise_family
from reforce_core.hand.spec import HandSpec
from reforce_core.sim.scene_file import SceneDescription


def scene_from_episode(record, spec: HandSpec, generator_config=None, source: dict | None = None) -> SceneDescription:
    """The scene of a generator episode (``EpisodeRecord``): its world, release time, lift and forces."""
    config = generator_config or GeneratorConfig()
    family = record.params["family"]
    plan = record.params["plan"]
    q0 = np.asarray(record.q_cmd[0], dtype=float)
    return SceneDescription(
        hand=spec.name, object=dict(family["object"]), palm_position_m=tuple(family["palm_position_m"]),
        object_in_base_m=tuple(family["object_in_base_m"]),
        initial_joint_positions_rad={n: float(v) for n, v in zip(spec.joint_names, q0)},
        release_support_after_s=float(plan["timeline_s"]["squeeze_end"]),
        palm_lift_height_m=float(plan["lift_height_m"]), palm_lift_duration_s=float(LIFT_DURATION_S),
        sim_config=config.sim_config.to_dict(), sensor_seed=int(record.params["sensor_seed"]),
        control_rate_hz=float(record.control_rate_hz),
        demo_force_n=np.asarray(record.force, dtype=float),
        demo_force_true_n=np.asarray(record.force_true, dtype=float),
        source=source, episode_params=record.params)


def scene_for_family(family: str, seed: int, spec: HandSpec) -> SceneDescription:
    """A scene with one object of ``family`` (drawn with ``seed``), fingers open, support never released."""
    config = GeneratorConfig(object_families=(family,))
    grasp = synthesise_family(config, 0, seed, spec)
    return SceneDescription(
        hand=spec.name, object=grasp.obj.to_dict(), palm_position_m=tuple(grasp.placement.palm_position_m),
        object_in_base_m=tuple(grasp.placement.object_in_base_m),
        initial_joint_positions_rad={n: float(v) for n, v in zip(spec.joint_names, grasp.q_open)},
        sim_config=config.sim_config.to_dict(), sensor_seed=seed,
        source={"object_family": family, "seed": seed})
