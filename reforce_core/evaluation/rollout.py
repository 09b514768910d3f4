"""Closed-loop rollouts: controllers driving HandSim on evaluation scenarios.

Per control step t (the generator's order, so that replaying the
demonstration's commands re-creates it exactly):

1. read q_t, F_t (sensor), force_true_t, palm and object poses;
2. q_cmd_t = controller(Observation(q_t, F_t, t·dt), Reference(q*_t, F*_t));
3. release the object's support once t·dt ≥ hold start; set the palm lift;
4. hold q_cmd_t for one control period.

``rollout_batch`` steps B scenarios in lockstep with one ``step_batch`` call
per control step (one batched policy evaluation for learned controllers).
Episodes of different lengths drop out of the batch as they end; a
simulation that diverges (``SimulationUnstable``) ends that episode only,
which is recorded as failed with the step and the reason.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reforce_core.controllers.base import Controller, ObservationBatch, ReferenceBatch
from reforce_core.data.generator import hold_result
from reforce_core.evaluation.metrics import EpisodeOutcome, score_episode
from reforce_core.evaluation.scenarios import Scenario
from reforce_core.sim.hand_sim import HandSim, SimulationUnstable


@dataclass
class Trajectory:
    """What one rollout recorded, per control step (arrays cut to the steps simulated)."""

    q_obs: np.ndarray        # [T, J] rad
    q_cmd: np.ndarray        # [T, J] rad
    force: np.ndarray        # [T, F] N, sensor reading
    force_true: np.ndarray   # [T, F] N, contact solver
    palm_pose: np.ndarray    # [T, 7]
    object_pose: np.ndarray  # [T, 7]
    failed: bool = False
    failure_reason: str = ""
    failed_at_step: int | None = None


def rollout_batch(controller: Controller, scenarios: list[Scenario], spec) -> list[Trajectory]:
    """Run ``controller`` on every scenario in lockstep; one ``Trajectory`` per scenario."""
    n_joints, n_fingers = spec.n_joints, spec.n_fingers
    sims, buffers, palm_paths = [], [], []
    for sc in scenarios:
        sim = HandSim(spec, sc.obj, sc.placement, sc.sim_config, sensor_seed=sc.sensor_seed)
        sim.reset(sc.q_initial)
        sims.append(sim)
        n = sc.n_steps
        buffers.append({k: np.zeros((n, w)) for k, w in (("q_obs", n_joints), ("q_cmd", n_joints),
                                                          ("force", n_fingers), ("force_true", n_fingers),
                                                          ("palm_pose", 7), ("object_pose", 7))})
        # Palm position per step (m): its placement raised by the scenario's lift profile.
        path = np.tile(np.asarray(sc.placement.palm_position_m, dtype=float), (n, 1))
        path[:, 2] += sc.lift_m
        palm_paths.append(path)
    batch = len(scenarios)
    ended = [sc.n_steps for sc in scenarios]
    failures: list[tuple[str, int] | None] = [None] * batch
    q0 = np.stack([sim.q_obs() for sim in sims])
    controller.reset_batch(q0)
    steps = max(ended)
    active = np.ones(batch, dtype=bool)
    q_obs = np.zeros((batch, n_joints))
    force = np.zeros((batch, n_fingers))
    q_ref = np.zeros((batch, n_joints))
    f_ref = np.zeros((batch, n_fingers))
    stamp = np.zeros(batch)
    live = list(range(batch))
    for t in range(steps):
        live = [b for b in live if t < ended[b]]
        active[:] = False
        active[live] = True
        if not live:
            break
        for b in live:
            sim, sc, buf = sims[b], scenarios[b], buffers[b]
            sim.read_into(buf["q_obs"][t], buf["force"][t], buf["force_true"][t], buf["palm_pose"][t],
                          buf["object_pose"][t])
            q_obs[b] = buf["q_obs"][t]
            force[b] = buf["force"][t]
            q_ref[b] = sc.q_ref[t]
            f_ref[b] = sc.force_ref[t]
            stamp[b] = t / sc.control_rate_hz
        q_cmd = controller.step_batch(ObservationBatch(q_obs.copy(), force.copy(), stamp.copy()),
                                      ReferenceBatch(q_ref.copy(), f_ref.copy()), active.copy())
        for b in live:
            sim = sims[b]
            buffers[b]["q_cmd"][t] = q_cmd[b]
            if t * sim.config.control_dt_s >= scenarios[b].hold_start_s:
                sim.set_object_supported(False)
            sim.set_palm_pose(palm_paths[b][t])
            try:
                sim.step(q_cmd[b])
            except (SimulationUnstable, ValueError) as err:
                failures[b] = (str(err) or type(err).__name__, t)
                ended[b] = t + 1
    out = []
    for buf, n, failure in zip(buffers, ended, failures):
        arrays = {k: v[:n] for k, v in buf.items()}
        if failure is None:
            out.append(Trajectory(**arrays))
        else:
            out.append(Trajectory(**arrays, failed=True, failure_reason=failure[0], failed_at_step=failure[1]))
    return out


def score_rollout(controller_name: str, scenario: Scenario, trajectory: Trajectory,
                  metric_force: str = "true") -> EpisodeOutcome:
    """The paper's per-episode metrics of one rollout (see ``evaluation.metrics``)."""
    common = dict(controller=controller_name, episode_index=scenario.episode_index,
                  object_family=scenario.object_family, perturbation=scenario.perturbation.family,
                  seed=scenario.seed)
    if trajectory.failed:
        return EpisodeOutcome(**common, n_steps=int(trajectory.q_obs.shape[0]), failed=True,
                              failure_reason=trajectory.failure_reason, failed_at_step=trajectory.failed_at_step,
                              threshold_n=scenario.obj.force_threshold_n)
    measured = trajectory.force_true if metric_force == "true" else trajectory.force
    hold = hold_result(trajectory.object_pose, trajectory.palm_pose, scenario.timeline_s, scenario.control_rate_hz)
    return score_episode(force=measured, force_ref=scenario.force_metric_ref, force_true=trajectory.force_true,
                         threshold_n=scenario.obj.force_threshold_n, hold=hold, **common)
