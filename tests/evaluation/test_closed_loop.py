"""Closed-loop (DAgger) samples: the re-created demonstrator, its labels, the file and training on it."""
from __future__ import annotations

import copy

import numpy as np
import pytest

from reforce_core.data.generator import episode_plan
from reforce_core.evaluation.closed_loop_samples import ClosedLoopConfig, generate_closed_loop_samples
from reforce_core.evaluation.rollout import Trajectory
from reforce_core.evaluation.scenarios import Perturbation, build_scenario
from reforce_core.sim.hand_sim import SimConfig
from reforce_core.tracker.checkpoint import load_checkpoint
from reforce_core.tracker.closed_loop import (
    ExpertConfig,
    check_plan_matches,
    demonstrator_commands,
    load_closed_loop_samples,
    relabel_rollout,
)

BASE_SEED = 3   # the eval_dataset fixture's


def test_the_recreated_demonstrator_replays_its_own_commands(eval_records, short_config, hand_spec):
    record = eval_records[0]
    drawn = episode_plan(short_config, record.episode_index, BASE_SEED, hand_spec, attempt=record.params["attempt"])
    check_plan_matches(record, drawn)
    commands = demonstrator_commands(drawn.regulated, hand_spec, 1.0 / record.control_rate_hz,
                                     np.asarray(record.force, dtype=np.float64))
    np.testing.assert_allclose(commands, record.q_cmd, atol=1e-5)   # the record stores float32


def demonstration_as_rollout(record, short_config, hand_spec):
    """(record, its re-created plan, its nominal scenario, the demonstration recorded as a rollout)."""
    drawn = episode_plan(short_config, record.episode_index, BASE_SEED, hand_spec, attempt=record.params["attempt"])
    scenario = build_scenario(record, Perturbation(), SimConfig(), hand_spec)
    as_rollout = Trajectory(q_obs=record.q_obs, q_cmd=record.q_cmd, force=record.force, force_true=record.force_true,
                            palm_pose=record.palm_pose, object_pose=record.object_pose)
    return record, drawn, scenario, as_rollout


def test_relabelling_the_demonstration_itself_gives_the_behaviour_cloning_labels(eval_records, short_config,
                                                                                  hand_spec):
    record, drawn, scenario, as_rollout = demonstration_as_rollout(eval_records[1], short_config, hand_spec)
    samples = relabel_rollout(scenario, as_rollout, drawn.regulated, hand_spec)
    assert len(samples) == record.n_steps - 1
    np.testing.assert_allclose(samples.delta_q, np.diff(record.q_cmd.astype(np.float64), axis=0), atol=2e-5)
    np.testing.assert_array_equal(samples.q_star, scenario.q_ref[:-1])
    np.testing.assert_array_equal(samples.force, record.force[:-1])
    # Response timing: state t gets c_t − c_{t−1}, the answer to its own reading.
    response = relabel_rollout(scenario, as_rollout, drawn.regulated, hand_spec, label_timing="response")
    assert len(response) == record.n_steps - 2
    np.testing.assert_allclose(response.delta_q, np.diff(record.q_cmd.astype(np.float64), axis=0)[:-1], atol=2e-5)
    np.testing.assert_array_equal(response.q_obs, record.q_obs[1:-1])
    np.testing.assert_array_equal(response.q_star, scenario.q_ref[1:-1])
    # A rollout that reads 0.2 N more during the hold (every finger engaged): each finger's flexion
    # label is the demonstration's minus the force law's answer, gain · dt · 0.2 N.
    start = int(np.ceil(scenario.timeline_s["squeeze_end"] * record.control_rate_hz))
    end = int(scenario.timeline_s["hold_end"] * record.control_rate_hz)
    pressed = as_rollout.force.astype(np.float64)
    pressed[start:end] += 0.2
    harder = relabel_rollout(scenario, Trajectory(**{**as_rollout.__dict__, "force": pressed}), drawn.regulated,
                             hand_spec)
    dt = 1.0 / record.control_rate_hz
    for j in np.flatnonzero(hand_spec.flexion_mask):
        answer = drawn.regulated.gain[hand_spec.joint_finger[j]] * dt * 0.2
        np.testing.assert_allclose(harder.delta_q[start:end - 1, j], samples.delta_q[start:end - 1, j] - answer,
                                   atol=1e-9)
    # An expert with twice the demonstrator's gain answers the same 0.2 N with twice the step, and the
    # plan it was given keeps its own gains.
    gains = drawn.regulated.gain.copy()
    twice = ExpertConfig(gain_scale=2.0)
    base_2 = relabel_rollout(scenario, as_rollout, drawn.regulated, hand_spec, expert=twice)
    harder_2 = relabel_rollout(scenario, Trajectory(**{**as_rollout.__dict__, "force": pressed}), drawn.regulated,
                               hand_spec, expert=twice)
    np.testing.assert_array_equal(drawn.regulated.gain, gains)
    for j in np.flatnonzero(hand_spec.flexion_mask):
        answer = 2.0 * drawn.regulated.gain[hand_spec.joint_finger[j]] * dt * 0.2
        np.testing.assert_allclose(harder_2.delta_q[start:end - 1, j], base_2.delta_q[start:end - 1, j] - answer,
                                   atol=1e-9)


def test_an_expert_that_regulates_toward_the_reference_answers_its_difference_from_the_plan(
        eval_records, short_config, hand_spec):
    record, drawn, scenario, as_rollout = demonstration_as_rollout(eval_records[1], short_config, hand_spec)
    plan_labels = relabel_rollout(scenario, as_rollout, drawn.regulated, hand_spec)
    reference_labels = relabel_rollout(scenario, as_rollout, drawn.regulated, hand_spec,
                                       expert=ExpertConfig(force_target="reference"))
    # During the hold every finger regulates: label t (c_{t+1} − c_t) differs by g·dt·(F*_{t+1} − target_{t+1}).
    start = int(np.ceil(scenario.timeline_s["squeeze_end"] * record.control_rate_hz))
    end = int(scenario.timeline_s["hold_end"] * record.control_rate_hz)
    dt = 1.0 / record.control_rate_hz
    target = drawn.regulated.force_target
    assert np.abs(scenario.force_ref[start + 1:end] - target[start + 1:end]).max() > 1e-3
    for j in np.flatnonzero(hand_spec.flexion_mask):
        finger = hand_spec.joint_finger[j]
        step = drawn.regulated.gain[finger] * dt * (scenario.force_ref[start + 1:end, finger]
                                                     - target[start + 1:end, finger])
        np.testing.assert_allclose(reference_labels.delta_q[start:end - 1, j] - plan_labels.delta_q[start:end - 1, j],
                                   step, atol=1e-9)
    with pytest.raises(ValueError, match="valid: plan, reference"):
        ExpertConfig(force_target="demonstration")    # a removed experiment
    with pytest.raises(ValueError, match="needs that force profile"):
        ExpertConfig(force_target="reference").plan_for(drawn.regulated, None)


def test_an_expert_with_a_larger_excess_gain_backs_off_harder_than_it_closes(eval_records, short_config,
                                                                             hand_spec):
    record = eval_records[1]
    drawn = episode_plan(short_config, record.episode_index, BASE_SEED, hand_spec, attempt=record.params["attempt"])
    plan = drawn.regulated
    dt = 1.0 / record.control_rate_hz
    start = int(plan.times.searchsorted(record.params["plan"]["timeline_s"]["squeeze_end"]))   # the hold
    flexion = np.flatnonzero(hand_spec.flexion_mask)
    gain = plan.gain[hand_spec.joint_finger[flexion]]
    for offset_n, expected_scale in ((0.3, 4.0), (-0.3, 2.0)):   # an excess, then a deficit
        measured = np.asarray(record.force, dtype=np.float64).copy()
        measured[start:start + 5] = plan.force_target[start:start + 5] + offset_n
        expert_plan = ExpertConfig(gain_scale=2.0, excess_gain_scale=4.0).plan_for(plan, measured)
        commands = demonstrator_commands(expert_plan, hand_spec, dt, measured)
        steps = np.diff(commands[start - 1:start + 5], axis=0)[:, flexion]
        np.testing.assert_allclose(steps, np.tile(-expected_scale * gain * dt * offset_n, (5, 1)), atol=1e-9)
    assert plan.excess_gain is None   # the plan given is left as it was


def test_an_expert_with_a_larger_step_bound_backs_off_a_large_excess_faster(eval_records, short_config, hand_spec):
    from reforce_core.data.demonstrator import MAX_REGULATION_STEP_RAD

    record = eval_records[1]
    plan = episode_plan(short_config, record.episode_index, BASE_SEED, hand_spec, attempt=record.params["attempt"]).regulated
    dt = 1.0 / record.control_rate_hz
    start = int(plan.times.searchsorted(record.params["plan"]["timeline_s"]["squeeze_end"]))   # the hold
    flexion = np.flatnonzero(hand_spec.flexion_mask)
    measured = np.asarray(record.force, dtype=np.float64).copy()
    measured[start:start + 5] = plan.force_target[start:start + 5] + 1000.0   # an excess no gain answers in time
    for max_step, expected in ((None, MAX_REGULATION_STEP_RAD), (0.06, 0.06)):
        expert_plan = ExpertConfig(gain_scale=2.0, max_step_rad=max_step).plan_for(plan, measured)
        commands = demonstrator_commands(expert_plan, hand_spec, dt, measured)
        steps = np.diff(commands[start - 1:start + 5], axis=0)[:, flexion]
        # Each flexion joint opens by the bound per step (unless a joint limit stops it first).
        at_limit = np.isclose(commands[start:start + 5][:, flexion], hand_spec.lower[flexion])
        np.testing.assert_allclose(np.where(at_limit, -expected, steps), -expected, atol=1e-9)
        assert not at_limit[0].all()
    assert plan.max_step_rad == MAX_REGULATION_STEP_RAD   # the plan given is left as it was


def test_a_plan_the_generator_no_longer_recreates_is_refused(eval_records, short_config, hand_spec):
    record = copy.deepcopy(eval_records[0])
    record.params["plan"]["fingers"][0]["force_gain_rad_per_ns"] += 0.1
    drawn = episode_plan(short_config, record.episode_index, BASE_SEED, hand_spec, attempt=record.params["attempt"])
    with pytest.raises(ValueError, match="re-creates its plan"):
        check_plan_matches(record, drawn)


def test_closed_loop_samples_file_and_training_on_it(eval_dataset, eval_records, tiny_checkpoint, hand_spec,
                                                     tmp_path):
    from reforce_core.data.storage import DatasetReader
    from reforce_core.tracker.checkpoint import load_checkpoint
    from reforce_core.tracker.config import TrainConfig
    from reforce_core.tracker.train import train_tracker

    out = tmp_path / "cl.npz"
    summary = generate_closed_loop_samples(ClosedLoopConfig(data=str(eval_dataset), checkpoint=str(tiny_checkpoint),
                                                            episodes=2, seed=0), out, progress=False)
    train_steps = {r.episode_index: r.n_steps for r in eval_records if r.split == "train"}
    assert summary["episodes_requested"] == 2 and summary["episodes_kept"] == 2
    arrays, loaded = load_closed_loop_samples(out, hand_spec)
    assert loaded == summary
    assert arrays["q_obs"].shape[0] in {a + b - 2 for a in train_steps.values() for b in train_steps.values()}
    assert np.abs(arrays["delta_q"]).max() > 0

    config = TrainConfig(epochs=1, steps_per_epoch=3, batch_size=64, shuffle_buffer_samples=400, val_max_samples=200,
                         val_batch_size=200, closed_loop_samples=str(out), closed_loop_fraction=0.5)
    result = train_tracker(DatasetReader(eval_dataset), tmp_path / "run", config, progress=False)
    assert load_checkpoint(result.final_checkpoint)["dataset_summary"]["closed_loop_samples"] == [summary]

    # A file of the previous format (with the command in force and the past reference) still loads.
    import json as json_module
    previous = tmp_path / "v3.npz"
    np.savez(previous, summary=np.array(json_module.dumps({**summary, "format_version": 3})), **arrays,
             q_cmd=arrays["q_obs"], q_star_past=arrays["q_star"], force_star_past=arrays["force_star"])
    old_arrays, _ = load_closed_loop_samples(previous, hand_spec)
    assert sorted(old_arrays) == sorted(arrays) and all(np.array_equal(old_arrays[k], arrays[k]) for k in arrays)

    broken = tmp_path / "broken.npz"
    broken.write_bytes(out.read_bytes()[:200])
    with pytest.raises(ValueError, match="not a closed-loop samples file"):
        load_closed_loop_samples(broken, hand_spec)
    with pytest.raises(FileNotFoundError, match="closed-loop-samples"):
        load_closed_loop_samples(tmp_path / "missing.npz", hand_spec)
    # Samples labelled with another timing than training's are refused.
    with pytest.raises(ValueError, match="train.samples.label_timing"):
        load_closed_loop_samples(out, hand_spec, label_timing="response")
    # The expert's settings are recorded with the samples; bad ones are refused before any rollout.
    assert summary["expert"] == {"gain_scale": 1.0, "force_target": "plan", "excess_gain_scale": None,
                                 "max_step_rad": None}
    for bad, match in (({"gain_scale": 0.0}, "gain_scale"), ({"gain_scale": float("inf")}, "gain_scale"),
                       ({"excess_gain_scale": -1.0}, "excess_gain_scale"), ({"max_step_rad": 0.0}, "max_step_rad"),
                       ({"force_target": "target"}, "expert force target")):
        with pytest.raises(ValueError, match=match):
            ExpertConfig(**bad)


class _LinearForceLaw:
    """A stand-in policy with a known force gain: Δq = −k · F on each finger's flexion joints."""

    def __init__(self, hand_spec, gain_rad_per_n_step):
        self.hand_spec = hand_spec
        self.gain = gain_rad_per_n_step

    def predict_update(self, q_obs, force, q_ref, force_ref):
        per_joint = np.asarray(force)[:, self.hand_spec.joint_finger]
        return np.where(self.hand_spec.flexion_mask, -self.gain * per_joint, 0.0)


def test_force_gain_report_measures_a_known_gain_and_the_demonstrators(eval_dataset, hand_spec):
    from reforce_core.data.storage import DatasetReader
    from reforce_core.tracker.diagnostics import force_gain_report, format_gain_report

    reader = DatasetReader(eval_dataset)
    report = force_gain_report(reader, _LinearForceLaw(hand_spec, 0.004), split="train", min_force_n=0.0)
    measured = [row for row in report["fingers"].values() if "policy_mean_rad_per_n_step" in row]
    assert measured
    dt = 1.0 / reader.meta["control_rate_hz"]
    for row in measured:
        assert row["policy_mean_rad_per_n_step"] == pytest.approx(0.004)
        assert 0.1 * dt <= row["demonstrator_mean_rad_per_n_step"] <= 0.6 * dt   # the generator's gain range
    assert "ratio" in format_gain_report(report)


def test_held_demos_only_skips_rollouts_of_demonstrations_that_dropped_their_object(eval_records, short_config,
                                                                                     tiny_checkpoint, hand_spec,
                                                                                     tmp_path):
    from reforce_core.data.storage import write_dataset

    records = copy.deepcopy(eval_records)
    train = [r for r in records if r.split == "train"]
    assert len(train) >= 2
    train[0].params["hold_result"] = {**train[0].params.get("hold_result", {}), "held": False}
    for r in train[1:]:
        r.params["hold_result"] = {**r.params.get("hold_result", {}), "held": True}
    path = tmp_path / "data"
    write_dataset(path, records, hand_spec=hand_spec, shard_size=8, base_seed=BASE_SEED,
                  generator_config=short_config.to_dict(), physics_rate_hz=short_config.physics_rate_hz)
    summaries = {}
    for held_only in (False, True):
        summaries[held_only] = generate_closed_loop_samples(
            ClosedLoopConfig(data=str(path), checkpoint=str(tiny_checkpoint), episodes=len(train), seed=0,
                             held_demos_only=held_only), tmp_path / f"cl_{held_only}.npz", progress=False)
    assert summaries[False]["episodes_kept"] == len(train) and summaries[False]["skipped_dropped_demos"] == 0
    assert summaries[True]["episodes_kept"] == len(train) - 1 and summaries[True]["skipped_dropped_demos"] == 1
    assert summaries[True]["samples"] == summaries[False]["samples"] - (train[0].n_steps - 1)


def test_closed_loop_samples_cli_reads_a_recipe_with_overrides(eval_dataset, tiny_checkpoint, hand_spec,
                                                               tmp_path, capsys):
    from reforce_core.cli import main

    out = tmp_path / "cli.npz"
    recipe = tmp_path / "rollouts.yaml"
    recipe.write_text(f"data: {eval_dataset}\ncheckpoint: {tiny_checkpoint}\nout: {out}\n"
                      "closed_loop:\n  episodes: 5\n  expert: {gain_scale: 2.0, excess_gain_scale: 4.0, "
                      "max_step_rad: 0.088, force_target: reference}\n")
    assert main(["closed-loop-samples", "--config", str(recipe), "--set", "closed_loop.episodes=1", "--quiet"]) == 0
    _, summary = load_closed_loop_samples(out, hand_spec)
    assert summary["episodes_requested"] == 1
    assert summary["expert"] == {"gain_scale": 2.0, "force_target": "reference", "excess_gain_scale": 4.0,
                                 "max_step_rad": 0.088}
    # The label timing is the checkpoint's, not a flag.
    assert summary["label_timing"] == load_checkpoint(tiny_checkpoint)["training_config"]["samples"]["label_timing"]
    capsys.readouterr()
    assert main(["closed-loop-samples", "--config", str(recipe), "--out", str(tmp_path / "bad.npz"),
                 "--set", "closed_loop.expert.max_step_rad=0", "--quiet"]) == 2
    assert "max_step_rad" in capsys.readouterr().err
    assert main(["closed-loop-samples", "--config", str(recipe), "--set", "closed_loop.workerz=2", "--quiet"]) == 2
    assert "unknown keys workerz" in capsys.readouterr().err
    assert not (tmp_path / "bad.npz").exists()


def _enveloped_copy(checkpoint, tmp_path, rate_rad=0.001, free_space_leak=0.5):
    """The tiny checkpoint with a reference envelope as its runtime setting whose lead and lag grow at
    ``rate_rad`` per step, pulled back by ``free_space_leak`` in free space (the defaults change most
    commands)."""
    from reforce_core.tracker.checkpoint import save_checkpoint
    from reforce_core.tracker.reference_envelope import ReferenceEnvelopeConfig

    payload = load_checkpoint(checkpoint)
    payload["runtime_settings"] = {"reference_envelope": ReferenceEnvelopeConfig(
        lead_rate_rad=rate_rad, lag_rate_rad=rate_rad, excess_margin_n=0.3, free_space_n=0.1,
        free_space_leak=free_space_leak).to_dict()}
    return save_checkpoint(tmp_path / f"enveloped_{rate_rad}_{free_space_leak}.pt", payload)


def test_the_controller_records_where_its_runtime_layers_changed_the_policys_command(tiny_checkpoint, hand_spec,
                                                                                      tmp_path):
    from reforce_core.controllers.base import ObservationBatch, ReferenceBatch
    from reforce_core.controllers.reforce import ReForceController

    enveloped = ReForceController.from_checkpoint(_enveloped_copy(tiny_checkpoint, tmp_path), hand_spec)
    bare = ReForceController.from_checkpoint(tiny_checkpoint, hand_spec)
    rng = np.random.default_rng(4)
    batch, q0 = 3, np.tile(hand_spec.clip(np.zeros(hand_spec.n_joints)), (3, 1))
    for controller in (enveloped, bare):
        controller.reset_batch(q0)
        controller.record_layer_changes()
    command = q0.copy()
    active = np.array([True, False, True])
    for _ in range(15):
        observation = ObservationBatch(hand_spec.clip(q0 + rng.uniform(0, 0.3, q0.shape)),
                                       rng.uniform(0, 1.5, (batch, hand_spec.n_fingers)), np.zeros(batch))
        reference = ReferenceBatch(hand_spec.clip(q0 + rng.uniform(0.2, 0.4, q0.shape)),
                                   rng.uniform(0, 1.5, (batch, hand_spec.n_fingers)))
        # The policy's own command from the same accumulated command, before the envelope.
        force_ref = enveloped._envelope.grip_reference(reference.force)
        rows = np.flatnonzero(active)
        policy = enveloped.tracker.step_batch(observation.q[rows], observation.force[rows], reference.q[rows],
                                              force_ref[rows], command[rows])
        out = enveloped.step_batch(observation, reference, active)
        bare.step_batch(observation, reference, active)
        expected = np.zeros(q0.shape)
        expected[rows] = out[rows] - policy
        np.testing.assert_array_equal(enveloped.layer_changes[-1], expected)
        command[rows] = out[rows]
    changes = np.stack(enveloped.layer_changes)
    assert changes.shape == (15, batch, hand_spec.n_joints)
    assert changes[:, 0].any() and not changes[:, 1].any()   # changed somewhere; the inactive row never
    assert not np.stack(bare.layer_changes).any()            # no runtime layers: the policy's command always
    enveloped.record_layer_changes(False)
    enveloped.step_batch(observation, reference)
    assert enveloped.layer_changes is None


def test_layer_changed_states_on_hand_made_changes():
    from reforce_core.evaluation.closed_loop_samples import layer_changed_states

    flexion = np.array([True, True, False])
    # [T=3, B=2, J=3] rad: enveloped minus policy command.
    changes = np.array([[[0.0, 0.0, 0.0], [0.002, 0.0, 0.0]],      # step 0: episode 1 pushed closed
                        [[0.0, -0.002, 0.0], [0.0, 0.0, 0.005]],   # step 1: episode 0 held open, 1 non-flexion
                        [[-0.0005, 0.0, 0.0], [0.0, 0.0, -0.02]]])  # step 2: under the tolerance; non-flexion
    np.testing.assert_array_equal(layer_changed_states(changes, "policy_states", 1e-3, flexion),
                                  [[False, True], [True, True], [False, True]])
    np.testing.assert_array_equal(layer_changed_states(changes, "not_held_back", 1e-3, flexion),
                                  [[False, False], [True, False], [False, False]])
    np.testing.assert_array_equal(layer_changed_states(changes, "policy_states", 1e-4, flexion)[2], [True, True])
    assert not layer_changed_states(changes, "all", 0.0, flexion).any()


def test_keeping_only_policy_states_drops_the_samples_the_envelope_changed(eval_dataset, tiny_checkpoint,
                                                                            hand_spec, tmp_path):
    checkpoint = _enveloped_copy(tiny_checkpoint, tmp_path, rate_rad=0.05, free_space_leak=0.0)
    arrays, summaries = {}, {}
    for keep in ("all", "policy_states"):
        summaries[keep] = generate_closed_loop_samples(
            ClosedLoopConfig(data=str(eval_dataset), checkpoint=str(checkpoint), episodes=3, seed=0, keep=keep,
                             keep_tolerance_rad=0.0),
            tmp_path / f"cl_{keep}.npz", progress=False)
        arrays[keep], _ = load_closed_loop_samples(tmp_path / f"cl_{keep}.npz", hand_spec)
    everything, policy = summaries["all"], summaries["policy_states"]
    assert everything["samples_dropped_by_layers"] == 0 and policy["keep"] == "policy_states"
    assert 0 < policy["samples_dropped_by_layers"] < everything["samples"]
    assert policy["samples"] + policy["samples_dropped_by_layers"] == everything["samples"]
    # The rollouts are the same: the kept samples are rows of the full set, in order.
    rows = {tuple(np.round(r, 6)) for r in np.concatenate([arrays["all"]["q_obs"], arrays["all"]["force"]], axis=1)}
    kept = np.concatenate([arrays["policy_states"]["q_obs"], arrays["policy_states"]["force"]], axis=1)
    assert all(tuple(np.round(r, 6)) in rows for r in kept)
    with pytest.raises(ValueError, match="closed_loop.keep"):
        ClosedLoopConfig(data=str(eval_dataset), checkpoint=str(checkpoint), keep="unchanged")
    with pytest.raises(ValueError, match="keep_tolerance_rad"):
        ClosedLoopConfig(data=str(eval_dataset), checkpoint=str(checkpoint), keep_tolerance_rad=float("nan"))
    with pytest.raises(ValueError, match="in every one of the"):   # a tight envelope leaves none
        generate_closed_loop_samples(ClosedLoopConfig(data=str(eval_dataset), checkpoint=str(
            _enveloped_copy(tiny_checkpoint, tmp_path)), episodes=3, seed=0, keep="policy_states",
            keep_tolerance_rad=0.0),
            tmp_path / "none.npz", progress=False)
