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
from reforce_core.data.hold import hold_result
from reforce_core.evaluation.metrics import EpisodeOutcome, score_episode
from reforce_core.evaluation.scenarios import Scenario
from reforce_core.sim.hand_sim import HandSim, SimulationUnstable, compile_scene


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
    physics_s: float = 0.0   # CPU seconds the rollout spent inside mj_step


def scenario_model(scenario: Scenario, spec):
    """The compiled MuJoCo model of a scenario's world, to share between the controllers run on it."""
    return compile_scene(spec, scenario.obj, scenario.placement, scenario.sim_config)


def rollout_batch(controller: Controller, scenarios: list[Scenario], spec, models: list | None = None) \
        -> list[Trajectory]:
    """Run ``controller`` on every scenario in lockstep; one ``Trajectory`` per scenario.

    ``models``: ``scenario_model`` of each scenario, when the caller compiled them once for several
    controllers (compiled here otherwise)."""
    n_joints, n_fingers = spec.n_joints, spec.n_fingers
    if models is not None and len(models) != len(scenarios):
        raise ValueError(f"got {len(models)} models for {len(scenarios)} scenarios")
    batch = len(scenarios)
    ended = [sc.n_steps for sc in scenarios]
    steps = max(ended)

    def per_step(width: int) -> np.ndarray:
        return np.zeros((batch, steps, width))

    # What is recorded, [B, T_max, ·]; a trajectory is its episode's rows cut to the steps simulated.
    recorded = {"q_obs": per_step(n_joints), "q_cmd": per_step(n_joints), "force": per_step(n_fingers),
                "force_true": per_step(n_fingers), "palm_pose": per_step(7), "object_pose": per_step(7)}
    # The controllers' inputs per step, padded past an episode's end with its last frame.
    q_ref, f_ref, palm_path = per_step(n_joints), per_step(n_fingers), per_step(3)
    stamp = np.zeros((batch, steps))
    sims = []
    for b, sc in enumerate(scenarios):
        sim = HandSim(spec, sc.obj, sc.placement, sc.sim_config, sensor_seed=sc.sensor_seed,
                      model=None if models is None else models[b])
        sim.reset(sc.q_initial)
        sims.append(sim)
        n = sc.n_steps
        q_ref[b, :n], q_ref[b, n:] = sc.q_ref, sc.q_ref[-1]
        f_ref[b, :n], f_ref[b, n:] = sc.force_ref, sc.force_ref[-1]
        # Palm position per step (m): its placement raised by the scenario's lift profile.
        palm_path[b, :n] = np.asarray(sc.placement.palm_position_m, dtype=float)
        palm_path[b, :n, 2] += sc.lift_m
        stamp[b] = np.arange(steps) / sc.control_rate_hz
    failures: list[tuple[str, int] | None] = [None] * batch
    # The step at which each episode's support is released (the first at or after its hold start),
    # and the steps at which its palm moves (the first, and those of the lift).
    release_at = [next((t for t in range(sc.n_steps) if t * sim.config.control_dt_s >= sc.hold_start_s), steps)
                  for sc, sim in zip(scenarios, sims)]
    palm_moves = np.ones((batch, steps), dtype=bool)
    palm_moves[:, 1:] = np.any(palm_path[:, 1:] != palm_path[:, :-1], axis=2)
    q0 = np.stack([sim.q_obs() for sim in sims])
    controller.reset_batch(q0)
    active = np.zeros(batch, dtype=bool)
    live = list(range(batch))
    q_obs, force, q_cmd_rec = recorded["q_obs"], recorded["force"], recorded["q_cmd"]
    force_true, palm_pose, object_pose = recorded["force_true"], recorded["palm_pose"], recorded["object_pose"]
    for t in range(steps):
        live = [b for b in live if t < ended[b]]
        if not live:
            break
        active[:] = False
        active[live] = True
        for b in live:
            sims[b].read_into(q_obs[b, t], force[b, t], force_true[b, t], palm_pose[b, t], object_pose[b, t])
        q_cmd = controller.step_batch(ObservationBatch(q_obs[:, t].copy(), force[:, t].copy(), stamp[:, t].copy()),
                                      ReferenceBatch(q_ref[:, t].copy(), f_ref[:, t].copy()), active.copy())
        q_cmd = np.asarray(q_cmd, dtype=float)
        if q_cmd.shape != (batch, n_joints):
            raise ValueError(f"{type(controller).__name__}.step_batch returned {q_cmd.shape}, not {(batch, n_joints)}")
        q_cmd_rec[:, t] = q_cmd
        # Checked before clipping: clipping would turn an infinite command into a joint limit.
        finite = np.isfinite(q_cmd).all(axis=1).tolist()
        q_cmd = spec.clip(q_cmd)
        moves = palm_moves[:, t].tolist()
        for b in live:
            sim = sims[b]
            if t == release_at[b]:
                sim.set_object_supported(False)
            if moves[b]:
                sim.set_palm_pose(palm_path[b, t])
            try:
                if not finite[b]:
                    raise ValueError(f"the controller's command at step {t} is not finite")
                sim.step_clipped(q_cmd[b])
            except (SimulationUnstable, ValueError) as err:
                failures[b] = (str(err) or type(err).__name__, t)
                ended[b] = t + 1
    out = []
    for b, (n, failure) in enumerate(zip(ended, failures)):
        arrays = {k: v[b, :n] for k, v in recorded.items()}
        if failure is None:
            out.append(Trajectory(**arrays, physics_s=sims[b].physics_s))
        else:
            out.append(Trajectory(**arrays, failed=True, failure_reason=failure[0], failed_at_step=failure[1],
                                  physics_s=sims[b].physics_s))
    return out


class ScenarioStepper:
    """One scenario's closed loop stepped a chunk of control steps at a time, in ``rollout_batch``'s order
    and arithmetic (a batch of one), so that concatenating the chunks gives ``rollout_batch``'s trajectory.

    It holds the simulation and the controller, not the trajectory: offline translation of a long bag
    keeps a chunk in memory, not the bag. The scenario gives the world, initial joints, sensor seed,
    hold start and control rate; the reference and palm lift come with each chunk.
    """

    def __init__(self, controller: Controller, scenario: Scenario, spec, model=None):
        self.controller, self.spec = controller, spec
        self.sim = HandSim(spec, scenario.obj, scenario.placement, scenario.sim_config,
                           sensor_seed=scenario.sensor_seed, model=model)
        self.sim.reset(scenario.q_initial)
        self.control_rate_hz = float(scenario.control_rate_hz)
        self.hold_start_s = float(scenario.hold_start_s)
        self._palm_home = np.asarray(scenario.placement.palm_position_m, dtype=float)
        self._last_palm: np.ndarray | None = None
        self._released = False
        self.steps = 0
        self.failure: tuple[str, int] | None = None
        controller.reset_batch(self.sim.q_obs()[None])

    @property
    def failed(self) -> bool:
        return self.failure is not None

    def run(self, q_ref: np.ndarray, force_ref: np.ndarray, lift_m: np.ndarray) -> Trajectory:
        """Step the next k control steps: reference q_ref [k, J] rad, force_ref [k, F] N, palm lift [k] m.

        Returns those steps' ``Trajectory`` (cut at a diverged simulation, which ends the run: ``failed``;
        later calls return nothing)."""
        n_joints, n_fingers = self.spec.n_joints, self.spec.n_fingers
        k = 0 if self.failed else int(q_ref.shape[0])
        recorded = {"q_obs": np.zeros((k, n_joints)), "q_cmd": np.zeros((k, n_joints)),
                    "force": np.zeros((k, n_fingers)), "force_true": np.zeros((k, n_fingers)),
                    "palm_pose": np.zeros((k, 7)), "object_pose": np.zeros((k, 7))}
        sim, active, done = self.sim, np.ones(1, dtype=bool), k
        for i in range(k):
            t = self.steps
            sim.read_into(recorded["q_obs"][i], recorded["force"][i], recorded["force_true"][i],
                          recorded["palm_pose"][i], recorded["object_pose"][i])
            q_cmd = self.controller.step_batch(
                ObservationBatch(recorded["q_obs"][i][None].copy(), recorded["force"][i][None].copy(),
                                 np.array([t / self.control_rate_hz])),
                ReferenceBatch(np.asarray(q_ref[i], dtype=float)[None].copy(),
                               np.asarray(force_ref[i], dtype=float)[None].copy()), active.copy())
            q_cmd = np.asarray(q_cmd, dtype=float)
            if q_cmd.shape != (1, n_joints):
                raise ValueError(f"{type(self.controller).__name__}.step_batch returned {q_cmd.shape}, "
                                 f"not {(1, n_joints)}")
            recorded["q_cmd"][i] = q_cmd[0]
            finite = bool(np.isfinite(q_cmd).all())
            q_cmd = self.spec.clip(q_cmd)
            palm = self._palm_home.copy()
            palm[2] += lift_m[i]
            if not self._released and t * sim.config.control_dt_s >= self.hold_start_s:
                sim.set_object_supported(False)
                self._released = True
            if self._last_palm is None or np.any(palm != self._last_palm):
                sim.set_palm_pose(palm)
            self._last_palm = palm
            self.steps += 1
            try:
                if not finite:
                    raise ValueError(f"the controller's command at step {t} is not finite")
                sim.step_clipped(q_cmd[0])
            except (SimulationUnstable, ValueError) as err:
                self.failure = (str(err) or type(err).__name__, t)
                done = i + 1
                break
        arrays = {key: value[:done] for key, value in recorded.items()}
        if self.failure is None:
            return Trajectory(**arrays, physics_s=sim.physics_s)
        return Trajectory(**arrays, failed=True, failure_reason=self.failure[0], failed_at_step=self.failure[1],
                          physics_s=sim.physics_s)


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
                         threshold_n=scenario.obj.force_threshold_n, hold=hold, timeline_s=scenario.timeline_s,
                         control_rate_hz=scenario.control_rate_hz, **common)
