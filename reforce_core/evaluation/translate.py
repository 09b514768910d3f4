"""Offline translation: a reference (q*, F*) executed closed loop in MuJoCo against a bag's scene.

The paper's translation of recorded demonstrations into robot trajectories: the scene file that
travels with a bag (``sim.scene_file``) re-creates the world, the reference drives the chosen
controller (replay, admittance or ReForce) in ``evaluation.rollout`` exactly as ``reforce eval``
runs it, and the rollout is scored with the paper's metrics (``evaluation.metrics``). A reference
bag made by ``reforce make-bag`` from an episode under a perturbation therefore gives the same E_F
as ``reforce eval`` of that episode, controller and perturbation (to float32 rounding of F* on the
wire).

``translate`` holds the reference and the trajectory as whole arrays (the yardstick);
``translate_stream`` steps the same closed loop chunk by chunk of the reference and scores it as it
goes (``EpisodeScoreAccumulator``), so memory is bounded by a chunk, not by the bag's length, and
gives the same figures (``tests/bags/test_translate_stream.py``).

Timing: step k is at k / control_rate_hz s after the reference's first sample; the support is
released at the scene's ``release_support_after_s`` and the palm lifted from then on, as the sim
driver does.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Callable, Iterable

import numpy as np

from reforce_core.controllers.base import Controller, Observation, ObservationBatch, Reference, ReferenceBatch
from reforce_core.controllers.registry import make_controller
from reforce_core.evaluation.metrics import EpisodeOutcome, EpisodeScoreAccumulator
from reforce_core.evaluation.rollout import ScenarioStepper, Trajectory, rollout_batch, score_rollout
from reforce_core.evaluation.scenarios import Perturbation, Scenario
from reforce_core.hand.spec import HandSpec
from reforce_core.sim.scene_file import SceneDescription


def scene_timeline(scene: SceneDescription, n_steps: int) -> dict:
    """The episode's phase times (s), for the hold metric: from its generator plan, else support release
    to the end of the reference."""
    plan = (scene.episode_params or {}).get("plan") or {}
    if "timeline_s" in plan:
        return dict(plan["timeline_s"])
    release = scene.release_support_after_s
    end = (n_steps - 1) / scene.control_rate_hz
    return {"squeeze_end": end if release is None else float(release), "hold_end": end}


def scenario_from_scene(scene: SceneDescription, q_ref: np.ndarray, force_ref: np.ndarray, spec: HandSpec,
                        metric_force: str = "true") -> Scenario:
    """A rollout scenario of ``scene`` driven by the reference ``q_ref`` [T, J] rad, ``force_ref`` [T, F] N.

    The metric's F_ref is the scene's demonstration force (contact solver for ``metric_force="true"``,
    sensor for ``"measured"``), cut or held to T steps; without one E_F is measured against F*."""
    if metric_force not in ("true", "measured"):
        raise ValueError(f"metric_force must be 'true' or 'measured', got {metric_force!r}")
    if scene.hand != spec.name:
        raise ValueError(f"the scene is for hand {scene.hand!r}, not {spec.name!r}")
    q_ref = spec.clip(np.asarray(q_ref, dtype=np.float64))
    force_ref = np.asarray(force_ref, dtype=np.float64)
    n = q_ref.shape[0]
    if q_ref.shape != (n, spec.n_joints) or force_ref.shape != (n, spec.n_fingers) or n < 1:
        raise ValueError(f"the reference must be [T, {spec.n_joints}] and [T, {spec.n_fingers}], got "
                         f"{q_ref.shape} and {force_ref.shape}")
    demo = scene.demo_force_true_n if metric_force == "true" else scene.demo_force_n
    if demo is None:
        metric_ref = force_ref.copy()
    else:
        demo = np.asarray(demo, dtype=np.float64)
        metric_ref = demo[np.minimum(np.arange(n), demo.shape[0] - 1)]
    rate = scene.control_rate_hz
    times = np.arange(n) / rate
    source = scene.source or {}
    perturbation = (source.get("perturbation") or {}).get("family", "nominal")
    release = scene.release_support_after_s
    return Scenario(
        episode_index=int(source.get("episode_index", 0)), object_family=scene.object_params().family,
        perturbation=Perturbation(family=perturbation), obj=scene.object_params(), placement=scene.placement(),
        sim_config=scene.simulation_config(), sensor_seed=int(scene.sensor_seed), q_initial=scene.initial_q(spec),
        q_ref=q_ref, force_ref=force_ref, force_metric_ref=metric_ref,
        demo_force_true=metric_ref if scene.demo_force_true_n is None else
        np.asarray(scene.demo_force_true_n, dtype=np.float64)[np.minimum(np.arange(n),
                                                                         len(scene.demo_force_true_n) - 1)],
        demo_force=metric_ref, demo_q_obs=q_ref.copy(),
        lift_m=np.array([scene.palm_lift_m(t) for t in times]),
        hold_start_s=float("inf") if release is None else float(release),
        timeline_s=scene_timeline(scene, n), control_rate_hz=float(rate), seed=int(source.get("base_seed", 0)))


class DelayedCommands(Controller):
    """A controller whose commands take effect ``delay_steps`` control steps late (the hand holds its initial
    joints until the first one lands): the timing of the ROS graph, where the driver applies a command that
    arrives after the reading it answers one period later. 0 steps: the evaluation's own timing."""

    def __init__(self, inner: Controller, delay_steps: int):
        super().__init__(inner.spec)
        if int(delay_steps) < 0:
            raise ValueError(f"delay_steps must be >= 0, got {delay_steps}")
        self.inner, self.delay_steps = inner, int(delay_steps)
        self.name = inner.name
        self._queue: deque = deque()

    def reset(self, q_initial: np.ndarray) -> None:
        self.inner.reset(q_initial)
        self._queue = deque([self.spec.clip(np.asarray(q_initial, dtype=float))] * self.delay_steps)

    def step(self, observation: Observation, reference: Reference) -> np.ndarray:
        self._queue.append(self.inner.step(observation, reference))
        return self._queue.popleft()

    def reset_batch(self, q_initial: np.ndarray) -> None:
        self.inner.reset_batch(q_initial)
        self._queue = deque([self.spec.clip(np.asarray(q_initial, dtype=float))] * self.delay_steps)

    def step_batch(self, observations: ObservationBatch, references: ReferenceBatch,
                   active: np.ndarray | None = None) -> np.ndarray:
        self._queue.append(np.asarray(self.inner.step_batch(observations, references, active), dtype=float))
        return self._queue.popleft()


def translate(scene: SceneDescription, q_ref: np.ndarray, force_ref: np.ndarray, controller: str, spec: HandSpec,
              controller_options: dict | None = None, metric_force: str = "true",
              built_controller=None, command_delay_steps: int = 0) -> tuple[Scenario, Trajectory, EpisodeOutcome]:
    """Run ``controller`` (a registry name) on the reference in the scene; (scenario, trajectory, metrics).

    ``command_delay_steps``: commands take effect this many control steps late (``DelayedCommands``;
    1 gives the ROS graph's timing, 0 the evaluation's)."""
    scenario = scenario_from_scene(scene, q_ref, force_ref, spec, metric_force)
    policy = built_controller or make_controller(controller, spec, **(controller_options or {}))
    if command_delay_steps:
        policy = DelayedCommands(policy, command_delay_steps)
    (trajectory,) = rollout_batch(policy, [scenario], spec)
    outcome = score_rollout(controller, scenario, trajectory, metric_force)
    return scenario, trajectory, outcome


@dataclass
class StreamedTranslation:
    """What ``translate_stream`` returns: the metrics, steps simulated, CPU s inside mj_step, and the
    reference clock's first and last simulated ticks (ns since the epoch)."""

    outcome: EpisodeOutcome
    steps: int
    physics_s: float
    start_ns: int
    end_ns: int


ChunkSink = Callable[[np.ndarray, np.ndarray, np.ndarray, Trajectory], None]


def translate_stream(scene: SceneDescription, chunks: Iterable[tuple[np.ndarray, np.ndarray, np.ndarray]],
                     controller: str, spec: HandSpec, controller_options: dict | None = None,
                     metric_force: str = "true", built_controller=None, command_delay_steps: int = 0,
                     on_chunk: ChunkSink | None = None) -> StreamedTranslation:
    """``translate`` on a reference that arrives in chunks, holding one chunk at a time.

    ``chunks``: (clock_ns [k] ns, q_ref [k, J] rad, force_ref [k, F] N) in time order, consecutive ticks
    of the control clock. ``on_chunk(clock_ns, q_ref, force_ref, trajectory)`` receives each chunk's
    simulated steps (the reference as given, cut to them), e.g. to write the robot bag. A simulation that
    diverges ends the run there, as in ``translate``. Same metrics as ``translate`` on the concatenated
    reference (to float summation order)."""
    if metric_force not in ("true", "measured"):
        raise ValueError(f"metric_force must be 'true' or 'measured', got {metric_force!r}")
    rate = scene.control_rate_hz
    demo = scene.demo_force_true_n if metric_force == "true" else scene.demo_force_n
    demo = None if demo is None else np.asarray(demo, dtype=np.float64)
    watch = {int(round(v * rate)) for v in scene_timeline(scene, 1).values()}
    stepper = scorer = scenario = None
    start_ns = end_ns = 0
    for clock_ns, q_ref, force_ref in chunks:
        clock_ns = np.asarray(clock_ns, dtype=np.int64)
        if clock_ns.size == 0:
            continue
        if stepper is None:
            # The first chunk's scenario carries the static parts: world, initial joints, seeds, hold start.
            scenario = scenario_from_scene(scene, q_ref, force_ref, spec, metric_force)
            policy = built_controller or make_controller(controller, spec, **(controller_options or {}))
            if command_delay_steps:
                policy = DelayedCommands(policy, command_delay_steps)
            stepper = ScenarioStepper(policy, scenario, spec)
            scorer = EpisodeScoreAccumulator(spec.n_fingers, scenario.obj.force_threshold_n, rate, watch)
            start_ns = int(clock_ns[0])
        elif stepper.failed:
            break
        first = stepper.steps
        steps = first + np.arange(clock_ns.size)
        lift = np.array([scene.palm_lift_m(t) for t in steps / rate])
        trajectory = stepper.run(spec.clip(np.asarray(q_ref, dtype=np.float64)),
                                 np.asarray(force_ref, dtype=np.float64), lift)
        k = trajectory.q_obs.shape[0]
        if k == 0:
            break
        metric_ref = (np.asarray(force_ref[:k], dtype=np.float64) if demo is None
                      else demo[np.minimum(steps[:k], demo.shape[0] - 1)])
        measured = trajectory.force_true if metric_force == "true" else trajectory.force
        scorer.update(measured, metric_ref, trajectory.force_true, trajectory.object_pose, trajectory.palm_pose)
        end_ns = int(clock_ns[k - 1])
        if on_chunk is not None:
            on_chunk(clock_ns[:k], np.asarray(q_ref[:k]), np.asarray(force_ref[:k]), trajectory)
    if stepper is None:
        raise ValueError("the reference has no samples")
    common = dict(controller=controller, episode_index=scenario.episode_index,
                  object_family=scenario.object_family, perturbation=scenario.perturbation.family,
                  seed=scenario.seed)
    if stepper.failed:
        outcome = EpisodeOutcome(**common, n_steps=stepper.steps, failed=True, failure_reason=stepper.failure[0],
                                 failed_at_step=stepper.failure[1], threshold_n=scenario.obj.force_threshold_n)
    else:
        outcome = scorer.outcome(**common, timeline_s=scene_timeline(scene, stepper.steps))
    return StreamedTranslation(outcome, stepper.steps, stepper.sim.physics_s, start_ns, end_ns)


def array_chunks(clock_ns: np.ndarray, q_ref: np.ndarray, force_ref: np.ndarray, chunk_steps: int):
    """A whole reference (clock [T] ns, q* [T, J] rad, F* [T, F] N) as ``translate_stream``'s chunks."""
    if int(chunk_steps) < 1:
        raise ValueError(f"chunk_steps must be >= 1, got {chunk_steps}")
    for lo in range(0, len(clock_ns), int(chunk_steps)):
        hi = lo + int(chunk_steps)
        yield clock_ns[lo:hi], q_ref[lo:hi], force_ref[lo:hi]
