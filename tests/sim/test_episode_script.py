"""The episode script (support release, palm lift, wrist target) and the scripted simulation a driver steps."""
from __future__ import annotations

import json

import numpy as np
import pytest

from reforce_core.paths import default_bag
from reforce_core.sim.episode_script import EpisodeScript, ScriptedHandSim, release_time_s
from reforce_core.sim.hand_sim import SimulationUnstable
from reforce_core.sim.scene_file import SceneDescription, load_scene

HOME_M = (0.1, 0.2, 0.3)


def scene(release_s=1.0, lift_m=0.05, lift_duration_s=2.0) -> SceneDescription:
    return SceneDescription(hand="xhand_right", object={}, palm_position_m=HOME_M, object_in_base_m=(0, 0, 0),
                            initial_joint_positions_rad={}, release_support_after_s=release_s,
                            palm_lift_height_m=lift_m, palm_lift_duration_s=lift_duration_s)


def test_release_time_is_the_scene_value_unless_overridden():
    assert release_time_s(scene(1.0), -1.0) == 1.0
    assert release_time_s(scene(1.0), 0.5) == 0.5
    assert release_time_s(scene(None), -1.0) is None
    assert release_time_s(scene(None), 0.0) == 0.0


def test_nothing_happens_before_the_first_command():
    script = EpisodeScript(scene(), release_support_after_s=1.0)
    step = script.step(5.0, object_supported=True)
    assert not step.release_support and step.palm_position_m is None
    assert script.elapsed_s(5.0) is None


def test_the_lift_follows_an_overridden_release_time_and_a_zero_duration_is_a_jump():
    script = EpisodeScript(scene(release_s=1.0, lift_duration_s=2.0), release_support_after_s=3.0)
    assert script.lift_m(3.0) == 0.0 and script.lift_m(4.0) == pytest.approx(0.025)
    jump = EpisodeScript(scene(release_s=1.0, lift_duration_s=0.0), release_support_after_s=1.0)
    assert jump.lift_m(0.999) == 0.0 and jump.lift_m(1.0) == 0.05


def test_release_and_minimum_jerk_lift_timed_from_the_first_command():
    script = EpisodeScript(scene(), release_support_after_s=1.0)
    assert script.start(10.0) and not script.start(11.0)      # the clock starts once
    before = script.step(10.5, object_supported=True)
    assert not before.release_support
    np.testing.assert_allclose(before.palm_position_m, HOME_M)   # the lift starts at the release
    at_release = script.step(11.0, object_supported=True)
    assert at_release.release_support
    np.testing.assert_allclose(at_release.palm_position_m, HOME_M)
    # min_jerk(a) = a^3 (10 - 15 a + 6 a^2): 0.103515625 at a = 1/4, 1/2 at a = 1/2, 1 from a = 1 on.
    for time_s, fraction in ((11.5, 0.103515625), (12.0, 0.5), (13.0, 1.0), (20.0, 1.0)):
        step = script.step(time_s, object_supported=False)
        assert not step.release_support               # released already: not again
        np.testing.assert_allclose(step.palm_position_m, (0.1, 0.2, 0.3 + 0.05 * fraction))
        assert step.palm_quat_wxyz is None


def test_no_release_time_means_never_and_the_lift_can_be_switched_off():
    never = EpisodeScript(scene(None), release_support_after_s=None)
    never.start(0.0)
    assert not never.step(100.0, object_supported=True).release_support
    still = EpisodeScript(scene(), release_support_after_s=1.0, apply_palm_lift=False)
    still.start(0.0)
    step = still.step(2.0, object_supported=True)
    assert step.release_support and step.palm_position_m is None


def test_a_wrist_target_replaces_the_lift_and_a_reset_forgets_it():
    script = EpisodeScript(scene(), release_support_after_s=1.0)
    script.start(0.0)
    quat = np.array([0.0, 1.0, 0.0, 0.0])
    assert script.set_wrist_target([0.5, 0.0, 0.4], quat)
    assert not script.set_wrist_target([0.5, 0.0, 0.45], quat)    # only the first one is "first"
    step = script.step(2.0, object_supported=False)
    np.testing.assert_allclose(step.palm_position_m, (0.5, 0.0, 0.45))
    np.testing.assert_allclose(step.palm_quat_wxyz, quat)
    script.reset()
    assert script.elapsed_s(3.0) is None and script.step(3.0, True).palm_position_m is None


@pytest.fixture(scope="module")
def bag_scene():
    return load_scene(default_bag())


def test_scripted_sim_releases_the_support_on_time_and_lifts_the_palm(bag_scene, hand_spec):
    hand = ScriptedHandSim(bag_scene, hand_spec, release_support_after_s=0.2)
    q0 = bag_scene.initial_q(hand_spec)
    assert hand.command(hand_spec.upper + 1.0)                   # first command; clipped to the limits
    np.testing.assert_array_equal(hand.q_cmd, hand_spec.upper)
    assert not hand.command(q0)
    events = []
    lift_steps = int(round((0.2 + bag_scene.palm_lift_duration_s) / hand.control_dt_s)) + 2
    for k in range(lift_steps):
        tick = hand.step()
        assert tick.failure is None and tick.q_obs.shape == (hand_spec.n_joints,)
        assert tick.force_n.shape == (hand_spec.n_fingers,)
        events += [(k, e) for e in tick.events]
    # Released at the first step whose start is >= 0.2 s after the command (the command came at t = 0).
    assert [k for k, _ in events] == [int(round(0.2 / hand.control_dt_s))]
    assert "object support released" in events[0][1]
    assert not hand.sim.object_supported
    np.testing.assert_allclose(hand.sim.palm_pose()[:3],
                               np.add(bag_scene.palm_position_m, (0, 0, bag_scene.palm_lift_height_m)), atol=1e-12)


def test_scripted_sim_softens_the_support_over_the_scene_duration_then_releases_it(bag_scene, hand_spec):
    from dataclasses import replace

    from reforce_core.sim.episode_script import SUPPORT_RELEASE_SOFTNESS

    softened = replace(bag_scene, support_release_s=0.03)
    hand = ScriptedHandSim(softened, hand_spec, release_support_after_s=0.2)
    assert hand.release.steps == int(round(0.03 / hand.control_dt_s))
    base = hand.sim.model.eq_solref[hand.sim._support_ids, 0].copy()
    hand.command(bag_scene.initial_q(hand_spec))
    release_k = int(round(0.2 / hand.control_dt_s))
    events, supported, scale = [], [], []
    for k in range(release_k + hand.release.steps + 2):
        tick = hand.step()
        events += [(k, e) for e in tick.events]
        supported.append(hand.sim.object_supported)
        scale.append(hand.sim.model.eq_solref[hand.sim._support_ids[0], 0] / base[0])
    steps = hand.release.steps
    assert [k for k, _ in events] == [release_k, release_k + steps]
    assert "softening over 3 control periods" in events[0][1] and "object support released" in events[1][1]
    # Held and softening geometrically for `steps` periods, then off with the scene's time constant back.
    assert all(supported[:release_k + steps]) and not any(supported[release_k + steps:])
    np.testing.assert_allclose(scale[release_k:release_k + steps],
                               SUPPORT_RELEASE_SOFTNESS ** (np.arange(1, steps + 1) / steps))
    assert scale[-1] == pytest.approx(1.0)
    # The driver's override wins over the scene's, and 0 is at once.
    assert ScriptedHandSim(softened, hand_spec, support_release_s=0.0).release.steps == 0
    with pytest.raises(ValueError, match="support release duration"):
        ScriptedHandSim(softened, hand_spec, support_release_s=float("nan"))


def test_a_scene_file_carries_its_support_release_duration(bag_scene, tmp_path):
    from dataclasses import replace

    path = replace(bag_scene, support_release_s=0.1).write(tmp_path / "scene.json")
    assert load_scene(path).support_release_s == pytest.approx(0.1)
    data = json.loads(path.read_text())
    del data["support_release_s"]                       # a scene written before the field: at once
    path.write_text(json.dumps(data))
    assert load_scene(path).support_release_s == 0.0
    for bad in (-0.5, "soon", None):
        data["support_release_s"] = bad
        path.write_text(json.dumps(data))
        with pytest.raises(ValueError, match="support_release_s must be a finite number of seconds >= 0"):
            load_scene(path)


def test_a_diverged_simulation_is_reset_and_counted(bag_scene, hand_spec):
    hand = ScriptedHandSim(bag_scene, hand_spec)
    hand.command(bag_scene.initial_q(hand_spec) + 0.1 * hand_spec.flexion_mask)
    hand.step()
    real_step = hand.sim.step

    def diverging_step(q_cmd):
        hand.sim.step = real_step
        raise SimulationUnstable("simulation diverged at t = 0.020 s")

    hand.sim.step = diverging_step      # one step of the physics "blows up"
    tick = hand.step()
    assert tick.failure is not None and "diverged" in tick.failure and tick.q_obs is None
    assert hand.failures == 1
    assert hand.script.elapsed_s(hand.time_s) is None          # the episode clock waits for a new command
    np.testing.assert_allclose(hand.q_cmd, bag_scene.initial_q(hand_spec))
    assert hand.step().failure is None


def test_a_scene_for_another_hand_is_refused(bag_scene, hand_spec):
    from dataclasses import replace

    with pytest.raises(ValueError, match="scene is for hand other_hand"):
        ScriptedHandSim(replace(bag_scene, hand="other_hand"), hand_spec)
