"""The episode script of a simulated scene: support release and palm lift, timed from the first joint command.

``EpisodeScript`` says, for a simulation time (s), whether the object's support
release is due and where the palm (hand base) is: the scene's minimum-jerk lift
from its home position (m), or a wrist target once one arrived.
``SupportRelease`` takes the support away once it is due, at once or softened
over a few control periods. ``ScriptedHandSim`` steps a ``HandSim`` of a scene
under that script, holding the latest joint command (rad, clipped to the
limits) between commands: what a hand driver runs once per control period.
No ROS here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from reforce_core.hand.spec import HandSpec
from reforce_core.sim.hand_sim import HandSim, SimulationUnstable
from reforce_core.sim.scene_file import SceneDescription
from reforce_core.trajectory import min_jerk

SUPPORT_RELEASE_SOFTNESS = 100.0
"""A softened support release: the factor the support welds' time constant grows by before they are switched off."""


def release_time_s(scene: SceneDescription, override_s: float) -> float | None:
    """The support release (s after the first command): ``override_s``, or the scene's when it is negative.

    None: the support is never released (a scene without a release time).
    """
    return scene.release_support_after_s if override_s < 0 else float(override_s)


@dataclass(frozen=True)
class ScriptStep:
    """What the script does before one simulation step.

    ``release_support``: the support release is due and the support is still on (``SupportRelease`` takes it
    away, at once or over a few steps). ``palm_position_m`` [3] (world, m)
    and ``palm_quat_wxyz`` [4] (unit quaternion, or None to keep the orientation): where the
    palm goes, or None to leave it where it is.
    """

    release_support: bool = False
    palm_position_m: np.ndarray | None = None
    palm_quat_wxyz: np.ndarray | None = None


class EpisodeScript:
    """The scene's timeline, started by the first joint command.

    - The object's support is released ``release_support_after_s`` s after the first
      command (None: never).
    - Until a wrist target arrives, the palm follows the scene's lift when ``apply_palm_lift``:
      a minimum-jerk rise of ``palm_lift_height_m`` over ``palm_lift_duration_s`` from the
      support release on (``lift_m``); once a target arrived, the palm goes there and the lift stops.
    Both attributes may be changed between steps.
    """

    def __init__(self, scene: SceneDescription, release_support_after_s: float | None,
                 apply_palm_lift: bool = True):
        self.scene = scene
        self.release_support_after_s = release_support_after_s
        self.apply_palm_lift = bool(apply_palm_lift)
        self.palm_home_m = np.asarray(scene.palm_position_m, dtype=float)
        self.first_command_s: float | None = None
        self.wrist_target: tuple[np.ndarray, np.ndarray] | None = None

    def start(self, time_s: float) -> bool:
        """Start the episode clock at simulation time ``time_s`` (s) unless it runs; True when it started now."""
        if self.first_command_s is not None:
            return False
        self.first_command_s = float(time_s)
        return True

    def elapsed_s(self, time_s: float) -> float | None:
        """Seconds since the first command at simulation time ``time_s``; None before it."""
        return None if self.first_command_s is None else float(time_s) - self.first_command_s

    def set_wrist_target(self, position_m: np.ndarray, quat_wxyz: np.ndarray) -> bool:
        """Send the palm to this world pose (m, unit quaternion w x y z) from now on; True for the first target."""
        first = self.wrist_target is None
        self.wrist_target = (np.asarray(position_m, dtype=float), np.asarray(quat_wxyz, dtype=float))
        return first

    def lift_m(self, elapsed_s: float) -> float:
        """Palm height above its home (m) ``elapsed_s`` s after the first command; 0 without a release."""
        height, duration = self.scene.palm_lift_height_m, self.scene.palm_lift_duration_s
        if self.release_support_after_s is None or height == 0.0:
            return 0.0
        since_release = elapsed_s - self.release_support_after_s
        if duration <= 0:
            return height if since_release >= 0 else 0.0
        return float(height * min_jerk(np.asarray(since_release / duration)))

    def step(self, time_s: float, object_supported: bool) -> ScriptStep:
        """The script's actions at simulation time ``time_s`` (s), the object being ``object_supported`` now."""
        elapsed = self.elapsed_s(time_s)
        release = (elapsed is not None and self.release_support_after_s is not None and object_supported
                   and elapsed >= self.release_support_after_s)
        if self.wrist_target is not None:
            return ScriptStep(release, *self.wrist_target)
        if self.apply_palm_lift and elapsed is not None:
            lift = np.array([0.0, 0.0, self.lift_m(elapsed)])
            return ScriptStep(release, self.palm_home_m + lift, None)
        return ScriptStep(release)

    def reset(self) -> None:
        """Back to before the first command: the clock stops and the wrist target is forgotten."""
        self.first_command_s = None
        self.wrist_target = None


def support_release_steps(duration_s: float, control_dt_s: float) -> int:
    """Control periods (of ``control_dt_s`` s) a support release of ``duration_s`` s (finite, >= 0) takes."""
    if not (math.isfinite(duration_s) and duration_s >= 0):
        raise ValueError(f"support release duration must be a finite number of seconds >= 0, got {duration_s}")
    return int(round(duration_s / control_dt_s))


class SupportRelease:
    """The object's support going once its release is due.

    ``steps`` 0: switched off at once. ``steps`` N > 0: the support's welds soften over N control periods, their
    time constant growing geometrically to SUPPORT_RELEASE_SOFTNESS times the scene's, and are switched off on the
    next one (the scene's time constant restored). The support is a stiff weld that holds the object in all six
    directions, so it can carry the fingers' unbalanced push; switched off in one step it lets that push land on the
    fingers at once, where a real table's support fades as the arm lifts. Softened, the load passes to the hand over
    N periods and the controllers see it coming.
    """

    def __init__(self, sim: HandSim, steps: int):
        if isinstance(steps, bool) or int(steps) != steps or steps < 0:
            raise ValueError(f"support release steps must be a whole number >= 0, got {steps!r}")
        self.sim, self.steps = sim, int(steps)
        self.done = 0   # control periods of the release done

    @property
    def finished(self) -> bool:
        """The support is off."""
        return self.done > self.steps

    def step(self, due: bool) -> str | None:
        """Apply the release for the control period about to run, ``due`` saying whether its time has come.

        Returns "softening" on the first softened period, "released" on the period the support goes, else None."""
        if not due or self.finished:
            return None
        first = self.done == 0
        if self.done == self.steps:
            self.sim.set_object_supported(False)
            self.sim.set_support_softness(1.0)
            event = "released"
        else:
            self.sim.set_support_softness(SUPPORT_RELEASE_SOFTNESS ** ((self.done + 1) / self.steps))
            event = "softening" if first else None
        self.done += 1
        return event

    def reset(self) -> None:
        """Back to before the release (the simulation's reset restores the support itself)."""
        self.done = 0


@dataclass(frozen=True)
class SimTick:
    """One control period of a ``ScriptedHandSim``.

    ``time_s`` simulation time after the step (s); ``q_obs`` [J] rad and ``force_n`` [F] N
    (sensor model) measured then; ``events``: one line per script event (support release);
    ``failure``: why the simulation diverged and was reset (``q_obs`` / ``force_n`` are None then).
    """

    time_s: float
    q_obs: np.ndarray | None
    force_n: np.ndarray | None
    events: tuple[str, ...] = ()
    failure: str | None = None


class ScriptedHandSim:
    """A HandSim of ``scene`` stepped under its ``EpisodeScript``, holding the latest joint command.

    Before the first command the fingers hold the scene's initial joints. A diverged
    simulation is reset to the scene's initial state (the episode clock too) and counted
    in ``failures``. ``support_release_s``: how long the support release takes (s, >= 0; None: the
    scene's ``support_release_s``), see ``SupportRelease``.
    """

    def __init__(self, scene: SceneDescription, spec: HandSpec, control_rate_hz: float | None = None,
                 sensor_seed: int | None = None, release_support_after_s: float | None = None,
                 apply_palm_lift: bool = True, support_release_s: float | None = None):
        if scene.hand != spec.name:
            raise ValueError(f"scene is for hand {scene.hand}, this simulation runs {spec.name}")
        self.scene = scene
        self.spec = spec
        self.sim: HandSim = scene.build_sim(spec, control_rate_hz=control_rate_hz, sensor_seed=sensor_seed)
        self.script = EpisodeScript(scene, release_support_after_s, apply_palm_lift)
        duration_s = scene.support_release_s if support_release_s is None else float(support_release_s)
        self.release = SupportRelease(self.sim, support_release_steps(duration_s, self.sim.config.control_dt_s))
        self.q_cmd = self.sim.q_cmd()
        self.failures = 0

    @property
    def control_dt_s(self) -> float:
        """One control period (s)."""
        return self.sim.config.control_dt_s

    @property
    def time_s(self) -> float:
        """Simulation time (s)."""
        return self.sim.time_s

    def command(self, q_cmd: np.ndarray) -> bool:
        """Hold ``q_cmd`` ([J] rad, clipped to the limits) from now on; True when it was the first command."""
        self.q_cmd = self.spec.clip(np.asarray(q_cmd, dtype=float))
        return self.script.start(self.sim.time_s)

    def set_wrist_target(self, position_m: np.ndarray, quat_wxyz: np.ndarray) -> bool:
        """See ``EpisodeScript.set_wrist_target``."""
        return self.script.set_wrist_target(position_m, quat_wxyz)

    def measure(self) -> SimTick:
        """What the hand reads now (joints rad, sensor forces N), without stepping: ``time_s`` stays."""
        return SimTick(self.sim.time_s, self.sim.q_obs(), self.sim.force())

    def step(self) -> SimTick:
        """Apply the script, advance one control period with the held command and measure."""
        action = self.script.step(self.sim.time_s, self.sim.object_supported)
        events = []
        release = self.release.step(action.release_support)
        if release is not None:
            what = "released" if release == "released" else \
                f"softening over {self.release.steps} control periods before its release"
            events.append(f"object support {what} at {self.script.elapsed_s(self.sim.time_s):.3f} s "
                          "after the first command")
        if action.palm_position_m is not None:
            self.sim.set_palm_pose(action.palm_position_m, action.palm_quat_wxyz)
        try:
            self.sim.step(self.q_cmd)
        except SimulationUnstable as err:
            self.failures += 1
            self.sim.reset(self.scene.initial_q(self.spec))
            self.script.reset()
            self.release.reset()
            self.q_cmd = self.sim.q_cmd()
            return SimTick(self.sim.time_s, None, None, tuple(events),
                           failure=f"{err}; reset the scene to its initial state")
        return SimTick(self.sim.time_s, self.sim.q_obs(), self.sim.force(), tuple(events))
