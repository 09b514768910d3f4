"""Rollouts re-create the demonstrations' worlds; perturbations are seeded; failures are recorded."""
import numpy as np
import pytest

from reforce_core.controllers import make_controller
from reforce_core.evaluation.metrics import summarize
from reforce_core.evaluation.rollout import rollout_batch, score_rollout
from reforce_core.evaluation.scenarios import FAMILIES, Perturbation, build_scenario, check_suite, suite_perturbation
from reforce_core.sim.hand_sim import HandSim, SimulationUnstable


def test_replay_on_nominal_reproduces_the_demonstration(eval_records, short_config, hand_spec):
    records = eval_records[:3]
    replay = make_controller("replay", hand_spec)
    # q*_t = the demonstration's command: the demonstration comes back step for step.
    instant = [build_scenario(r, Perturbation(), short_config.sim_config, hand_spec, reference_mode="instant")
               for r in records]
    for record, traj in zip(records, rollout_batch(replay, instant, hand_spec)):
        assert not traj.failed and traj.q_obs.shape == record.q_obs.shape
        assert np.max(np.abs(traj.q_obs - record.q_obs)) < 1e-5
        assert np.max(np.abs(traj.force_true - record.force_true)) < 1e-3
        assert np.allclose(traj.object_pose[:, :3], record.object_pose[:, :3], atol=1e-5)
    # The trained-on reference (future-window mean of up to 16 frames) leads the demonstration by about
    # 8 frames, so the joints stay near the demonstration's but not on them.
    future = [build_scenario(r, Perturbation(), short_config.sim_config, hand_spec) for r in records]
    for record, traj in zip(records, rollout_batch(replay, future, hand_spec)):
        assert 1e-3 < np.mean(np.abs(traj.q_obs - record.q_obs)) < 0.15


def test_the_future_mean_reference_by_hand(eval_records, short_config, hand_spec):
    from reforce_core.data.reference import future_mean_reference

    # A ramp r_t = t: the 16-frame future mean leads it by 8.5 frames; the last frame keeps its value.
    ramp = np.arange(40, dtype=float)[:, None]
    mean = future_mean_reference(ramp, 16)
    np.testing.assert_allclose(mean[:20, 0], np.arange(20) + 8.5)
    assert mean[-1, 0] == 39.0
    with pytest.raises(ValueError, match="valid: future_mean, instant"):
        build_scenario(eval_records[0], Perturbation(), short_config.sim_config, hand_spec,
                       reference_mode="extrapolated")


def test_suites_are_seeded_and_documented_families_differ(hand_spec):
    with pytest.raises(ValueError, match="valid suites: nominal, joint_offset"):
        check_suite("hard")
    a = [suite_perturbation("default", i, 4, hand_spec.n_fingers) for i in range(40)]
    b = [suite_perturbation("default", i, 4, hand_spec.n_fingers) for i in range(40)]
    c = [suite_perturbation("default", i, 5, hand_spec.n_fingers) for i in range(40)]
    assert a == b and a != c
    assert {p.family for p in a} == set(FAMILIES)               # the default suite mixes all families
    offset = suite_perturbation("joint_offset", 3, 0, hand_spec.n_fingers)
    assert all(0.05 <= abs(v) <= 0.15 for v in offset.finger_offset_rad)
    shift = suite_perturbation("object_shift", 3, 0, hand_spec.n_fingers)
    assert 0.9 <= shift.size_scale <= 1.1 and 0.005 <= np.linalg.norm(shift.shift_m) <= 0.010
    assert 0.5 <= suite_perturbation("stiffness", 3, 0, 5).timeconst_scale <= 2.0
    sensor = suite_perturbation("sensor", 3, 0, 5)
    assert sensor.sensor_noise_n == 0.05 and sensor.sensor_latency_steps in (2, 3)


def test_perturbations_change_the_scenario(eval_records, short_config, hand_spec):
    record = eval_records[2]
    nominal = build_scenario(record, Perturbation(), short_config.sim_config, hand_spec)
    offset = build_scenario(record, Perturbation("joint_offset", finger_offset_rad=(0.1, -0.1, 0.1, 0.1, 0.1)),
                            short_config.sim_config, hand_spec)
    diff = offset.q_ref - nominal.q_ref
    flex_index = hand_spec.finger_flexion_joints(1)
    clipped = np.isclose(offset.q_ref, hand_spec.lower) | np.isclose(offset.q_ref, hand_spec.upper)
    assert np.all((np.isclose(diff[:, flex_index], -0.1)) | clipped[:, flex_index])
    assert np.allclose(diff[:, ~hand_spec.flexion_mask], 0.0)
    soft = build_scenario(record, Perturbation("stiffness", timeconst_scale=2.0), short_config.sim_config, hand_spec)
    assert soft.obj.contact_timeconst_s == pytest.approx(2 * nominal.obj.contact_timeconst_s)
    moved = build_scenario(record, Perturbation("object_shift", size_scale=1.1, shift_m=(-0.01, 0.0, 0.0)),
                           short_config.sim_config, hand_spec)
    assert moved.placement.object_in_base_m[0] >= 0.009 + moved.obj.radius_toward_palm + 0.001 - 1e-12
    noisy = build_scenario(record, Perturbation("sensor", sensor_noise_n=0.05, sensor_latency_steps=3),
                           short_config.sim_config, hand_spec)
    assert noisy.sim_config.sensor.latency_steps == 3 and noisy.sim_config.sensor.noise_std_n == 0.05
    assert np.array_equal(noisy.force_metric_ref, record.force_true)


def test_an_unstable_simulation_is_recorded_and_the_rest_complete(eval_records, short_config, hand_spec, monkeypatch):
    scenarios = [build_scenario(r, Perturbation(), short_config.sim_config, hand_spec, seed=11)
                 for r in eval_records[:3]]
    original = HandSim.step_clipped
    target_seed = scenarios[1].sensor_seed

    def flaky(self, q_cmd):
        if self.obj is scenarios[1].obj and self.physics_steps >= 40 * self.config.substeps:
            raise SimulationUnstable("simulation diverged at t = 0.400 s")
        return original(self, q_cmd)

    monkeypatch.setattr(HandSim, "step_clipped", flaky)
    trajectories = rollout_batch(make_controller("replay", hand_spec), scenarios, hand_spec)
    outcomes = [score_rollout("replay", s, t) for s, t in zip(scenarios, trajectories)]
    assert [o.failed for o in outcomes] == [False, True, False]
    assert outcomes[1].failed_at_step == 40 and "diverged" in outcomes[1].failure_reason
    assert outcomes[1].seed == 11 and target_seed == scenarios[1].sensor_seed
    assert trajectories[0].q_obs.shape[0] == eval_records[0].n_steps
    summary = summarize(outcomes, hand_spec.finger_names)
    assert summary["sim_failed"] == 1 and summary["completed"] == 2
    assert summary["sim_failed_episodes"][0]["episode_index"] == eval_records[1].episode_index


def test_a_non_finite_command_fails_its_episode_only_and_commands_are_clipped(eval_records, short_config, hand_spec):
    from reforce_core.controllers.replay import ReplayController

    class Faulty(ReplayController):
        """Replay whose command for episode 1 turns NaN at step 25, for episode 2 infinite at step 30, and
        overshoots the limits for episode 0."""

        def reset_batch(self, q_initial):
            super().reset_batch(q_initial)
            self.t = 0

        def step_batch(self, observations, references, active=None):
            out = super().step_batch(observations, references, active)
            out[0] = out[0] + 5.0
            if self.t == 25:
                out[1, 3] = np.nan
            if self.t == 30:
                out[2, 0] = np.inf
            self.t += 1
            return out

    scenarios = [build_scenario(r, Perturbation(), short_config.sim_config, hand_spec) for r in eval_records[:3]]
    trajectories = rollout_batch(Faulty(hand_spec), scenarios, hand_spec)
    assert [t.failed for t in trajectories] == [False, True, True]
    assert trajectories[1].failed_at_step == 25 and "not finite" in trajectories[1].failure_reason
    assert trajectories[2].failed_at_step == 30 and "not finite" in trajectories[2].failure_reason
    assert trajectories[1].q_obs.shape[0] == 26 and trajectories[0].q_obs.shape[0] == eval_records[0].n_steps
    # What the controller asked is recorded; what the hand got stayed within the limits.
    assert np.all(trajectories[0].q_cmd > hand_spec.upper)
    assert np.all(trajectories[0].q_obs <= hand_spec.upper + 0.02)
