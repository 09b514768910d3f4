"""Checkpoint round trip, hand checks, the numpy runtime against torch, input rules, the controller adapter."""
from __future__ import annotations

import numpy as np
import pytest
import torch

import reforce_core
from reforce_core.controllers.base import Observation, ObservationBatch, Reference, ReferenceBatch
from reforce_core.hand.spec import HandSpec, HandSpecMismatch
from reforce_core.tracker.checkpoint import CHECKPOINT_FORMAT_VERSION, load_checkpoint, save_checkpoint
from reforce_core.controllers.reforce import ReForceController
from reforce_core.tracker.layout import FingerLayout
from reforce_core.tracker.normalization import InputNormalizer
from reforce_core.tracker.runtime import InvalidInput, ReForceTracker
from reforce_core.tracker.train import build_policy

torch.set_num_threads(1)


def inputs(hand, n, seed=0):
    rng = np.random.default_rng(seed)
    span = hand.upper - hand.lower
    q = hand.lower + rng.uniform(0, 1, (n, hand.n_joints)) * span
    q_ref = np.clip(q + rng.normal(0, 0.1, q.shape), hand.lower, hand.upper)
    force = np.maximum(rng.normal(0.3, 0.5, (n, hand.n_fingers)), 0)
    force_ref = np.maximum(rng.normal(0.5, 0.5, (n, hand.n_fingers)), 0)
    return q, force, q_ref, force_ref


def torch_reference(payload, hand, q, force, q_ref, force_ref):
    """Δq from the torch model rebuilt from the checkpoint, on the training-time feature path."""
    model_config = payload["model_config"]
    layout = FingerLayout(tuple(model_config["finger_names"]),
                          tuple(tuple(j) for j in model_config["finger_joint_indices"]),
                          tuple(model_config["finger_trunk"]), hand.n_joints)
    policy = build_policy(model_config, layout)
    policy.load_state_dict(payload["state_dict"])
    normalizer = InputNormalizer.from_dict(payload["normalization"])
    x = normalizer.features(payload["input_variant"], q, force, q_ref, force_ref)
    with torch.no_grad():
        return policy(torch.tensor(x, dtype=torch.float32)).numpy()


def test_checkpoint_is_self_describing_and_loads_weights_only(tiny_run, tiny_source, hand_spec):
    payload = torch.load(tiny_run.final_checkpoint, weights_only=True)
    assert payload["format"] == "reforce-tracker" and payload["format_version"] == CHECKPOINT_FORMAT_VERSION
    assert payload["package_version"] == reforce_core.__version__
    assert payload["hand_spec"] == hand_spec.to_dict() and payload["hand_spec_hash"] == hand_spec.hash
    assert payload["input_variant"] == "error_features"
    assert payload["training_config"]["samples"]["mixture"] == [0.7, 0.2, 0.1]
    assert payload["dataset_summary"]["episodes"] == len(tiny_source.records)
    assert set(payload["normalization"]["stats"]) == {"q", "F", "q_err", "F_err"}
    assert payload["model_config"]["finger_names"] == list(hand_spec.finger_names)
    assert len(payload["history"]["val_loss"]) == 2


def test_runtime_equals_torch_and_single_step_equals_batch(tiny_run, hand_spec):
    payload = load_checkpoint(tiny_run.final_checkpoint)
    tracker = ReForceTracker.from_checkpoint(tiny_run.final_checkpoint, hand_spec)
    q, force, q_ref, force_ref = inputs(hand_spec, 50)
    expected = torch_reference(payload, hand_spec, q, force, q_ref, force_ref)
    np.testing.assert_allclose(tracker.predict_update(q, force, q_ref, force_ref), expected, atol=1e-5, rtol=0)
    q_cmd = np.clip(q + 0.05, hand_spec.lower, hand_spec.upper)
    batched = tracker.step_batch(q, force, q_ref, force_ref, q_cmd)
    np.testing.assert_allclose(batched, np.clip(q_cmd + expected, hand_spec.lower, hand_spec.upper), atol=1e-5)
    for b in range(len(q)):
        tracker.reset(q_cmd[b])
        single = tracker.step(q[b], force[b], q_ref[b], force_ref[b])
        np.testing.assert_allclose(single, batched[b], atol=1e-6)
        np.testing.assert_array_equal(tracker.q_cmd, single)


def test_a_checkpoint_of_a_removed_experiment_is_refused(tiny_run, hand_spec):
    from reforce_core.tracker.checkpoint import CheckpointError

    payload = load_checkpoint(tiny_run.final_checkpoint)
    payload["model_config"]["reference_lead_frames"] = 4.5     # the removed reference-lead experiment
    with pytest.raises(CheckpointError, match="reference_lead_frames 4.5, a removed experiment"):
        ReForceTracker.from_payload(payload, hand_spec)
    payload["model_config"]["reference_lead_frames"] = 0.0     # as the shipped model's config says: fine
    ReForceTracker.from_payload(payload, hand_spec)
    payload["input_variant"] = "error_features_history"        # a removed input variant
    with pytest.raises(CheckpointError, match="unknown input variant"):
        ReForceTracker.from_payload(payload, hand_spec)


def test_save_load_gives_identical_outputs(tiny_run, hand_spec, tmp_path):
    copy = save_checkpoint(tmp_path / "copy.pt", load_checkpoint(tiny_run.final_checkpoint))
    a = ReForceTracker.from_checkpoint(tiny_run.final_checkpoint)
    b = ReForceTracker.from_checkpoint(copy, hand_spec)
    q, force, q_ref, force_ref = inputs(hand_spec, 20, seed=4)
    np.testing.assert_array_equal(a.predict_update(q, force, q_ref, force_ref),
                                  b.predict_update(q, force, q_ref, force_ref))


def test_command_accumulates_and_stays_within_limits(tiny_run, hand_spec):
    tracker = ReForceTracker.from_checkpoint(tiny_run.final_checkpoint, hand_spec)
    q, force, q_ref, force_ref = inputs(hand_spec, 1, seed=2)
    tracker.reset(hand_spec.upper + 1.0)  # clipped on reset
    np.testing.assert_array_equal(tracker.q_cmd, hand_spec.upper)
    previous = tracker.q_cmd
    for _ in range(30):
        command = tracker.step(q[0], force[0], q_ref[0], force_ref[0])
        assert np.all(command >= hand_spec.lower) and np.all(command <= hand_spec.upper)
        assert np.all(np.abs(command - previous) <= 0.088 + 1e-12)
        previous = command
    with pytest.raises(RuntimeError, match="reset"):
        ReForceTracker.from_checkpoint(tiny_run.final_checkpoint).step(q[0], force[0], q_ref[0], force_ref[0])


def test_non_finite_input_is_rejected_and_leaves_the_command_unchanged(tiny_run, hand_spec):
    tracker = ReForceTracker.from_checkpoint(tiny_run.final_checkpoint, hand_spec)
    q, force, q_ref, force_ref = (a[0] for a in inputs(hand_spec, 1, seed=3))
    tracker.reset(q)
    tracker.step(q, force, q_ref, force_ref)
    before = tracker.q_cmd
    bad_cases = [
        (np.where(np.arange(len(q)) == 4, np.nan, q), force, q_ref, force_ref),
        (q, np.where(np.arange(len(force)) == 1, np.inf, force), q_ref, force_ref),
        (q, force, np.full_like(q_ref, -np.inf), force_ref),
        (q, force, q_ref, np.where(np.arange(len(force)) == 0, np.nan, force_ref)),
        (q[:-1], force, q_ref, force_ref),
        (q, force, q_ref, force_ref[:1]),
        (q, force, q_ref, ["x"] * len(force_ref)),
        ([None] * len(q), force, q_ref, force_ref),
    ]
    for case in bad_cases:
        with pytest.raises(InvalidInput):
            tracker.step(*case)
        np.testing.assert_array_equal(tracker.q_cmd, before)
    with pytest.raises(InvalidInput, match=r"q_obs\[4\]"):
        tracker.step(*bad_cases[0])
    with pytest.raises(InvalidInput):
        tracker.step_batch(q[None], force[None], q_ref[None] * np.nan, force_ref[None], before[None])
    # The tracker still works after rejected inputs.
    after = tracker.step(q, force, q_ref, force_ref)
    assert np.all(np.isfinite(after))


def test_missing_force_reading_is_dropout(tiny_run, hand_spec):
    tracker = ReForceTracker.from_checkpoint(tiny_run.final_checkpoint, hand_spec)
    q, force, q_ref, force_ref = (a[0] for a in inputs(hand_spec, 1, seed=5))

    def one_step(force_reading):
        tracker.reset(q)
        return tracker.step(q, force_reading, q_ref, force_ref)

    np.testing.assert_array_equal(one_step(None), one_step(np.zeros(hand_spec.n_fingers)))
    partial = force.copy()
    partial[2] = np.nan
    zeroed = force.copy()
    zeroed[2] = 0.0
    np.testing.assert_array_equal(one_step(partial), one_step(zeroed))
    np.testing.assert_array_equal(one_step([None if i == 2 else v for i, v in enumerate(force)]), one_step(zeroed))
    assert not np.array_equal(one_step(force + 3.0), one_step(zeroed)), "force should matter"
    np.testing.assert_allclose(tracker.step_batch(q[None], partial[None], q_ref[None], force_ref[None], q[None])[0],
                               one_step(zeroed), atol=1e-6)


def test_checkpoint_for_another_hand_is_refused(tiny_run, hand_spec, tmp_path):
    other = hand_spec.to_dict()
    other["name"] = "xhand_left"
    other["upper"] = [u - 0.01 for u in other["upper"]]
    other_spec = HandSpec.from_dict(other)
    with pytest.raises(HandSpecMismatch) as err:
        ReForceTracker.from_checkpoint(tiny_run.final_checkpoint, hand_spec=other_spec)
    assert "xhand_right" in str(err.value) and "xhand_left" in str(err.value)
    with pytest.raises(HandSpecMismatch):
        ReForceController.from_checkpoint(tiny_run.final_checkpoint, spec=other_spec)
    # A checkpoint whose stored hand was edited without its hash is damaged.
    payload = load_checkpoint(tiny_run.final_checkpoint)
    payload["hand_spec"] = other
    tampered = tmp_path / "tampered.pt"
    torch.save(payload, tampered)
    with pytest.raises(ValueError, match="hand_spec_hash"):
        ReForceTracker.from_checkpoint(tampered)


def test_corrupt_and_foreign_files_raise_clear_value_errors(tiny_run, tmp_path):
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(tiny_run.final_checkpoint.read_bytes()[:2000])
    text = tmp_path / "notes.pt"
    text.write_text("not a checkpoint")
    foreign = tmp_path / "foreign.pt"
    torch.save({"model": torch.zeros(3)}, foreign)
    newer = tmp_path / "newer.pt"
    payload = load_checkpoint(tiny_run.final_checkpoint)
    payload["format_version"] = CHECKPOINT_FORMAT_VERSION + 1
    torch.save(payload, newer)
    for path, message in ((truncated, "not a readable"), (text, "not a readable"), (foreign, "format None"),
                          (newer, "format version")):
        with pytest.raises(ValueError, match=message):
            ReForceTracker.from_checkpoint(path)
    with pytest.raises(FileNotFoundError):
        ReForceTracker.from_checkpoint(tmp_path / "absent.pt")


def test_the_controllers_batched_path_keeps_one_command_per_row(tiny_run, hand_spec):
    tracker = ReForceTracker.from_checkpoint(tiny_run.final_checkpoint, hand_spec)
    controller = ReForceController(tracker, hand_spec)
    q, force, q_ref, force_ref = inputs(hand_spec, 4, seed=6)
    controller.reset_batch(q)
    for _ in range(3):
        out = controller.step_batch(ObservationBatch(q, force, np.zeros(4)), ReferenceBatch(q_ref, force_ref))
    for b in range(4):
        tracker.reset(q[b])
        for _ in range(3):
            single = tracker.step(q[b], force[b], q_ref[b], force_ref[b])
        np.testing.assert_allclose(out[b], single, atol=1e-6)


def test_controller_adapter_follows_the_shared_interface(tiny_run, hand_spec):
    controller = ReForceController.from_checkpoint(tiny_run.final_checkpoint, spec=hand_spec)
    tracker = ReForceTracker.from_checkpoint(tiny_run.final_checkpoint, hand_spec)
    q, force, q_ref, force_ref = inputs(hand_spec, 3, seed=7)
    controller.reset(q[0])
    tracker.reset(q[0])
    for _ in range(2):
        command = controller.step(Observation(q[0], force[0]), Reference(q_ref[0], force_ref[0]))
        np.testing.assert_array_equal(command, tracker.step(q[0], force[0], q_ref[0], force_ref[0]))
    controller.reset_batch(q)
    active = np.array([True, False, True])
    out = controller.step_batch(ObservationBatch(q, force, np.zeros(3)), ReferenceBatch(q_ref, force_ref), active)
    np.testing.assert_array_equal(out[1], hand_spec.clip(q[1]))
    tracker.reset(q[2])
    np.testing.assert_allclose(out[2], tracker.step(q[2], force[2], q_ref[2], force_ref[2]), atol=1e-6)


def test_runtime_bound_holds_for_extreme_inputs(tiny_run, hand_spec):
    tracker = ReForceTracker.from_checkpoint(tiny_run.final_checkpoint, hand_spec)
    rng = np.random.default_rng(8)
    for _ in range(20):
        q, q_ref = rng.choice([-1e6, 1e6], size=(2, hand_spec.n_joints))
        force, force_ref = rng.choice([-1e6, 0.0, 1e6], size=(2, hand_spec.n_fingers))
        q_cmd = (hand_spec.lower + hand_spec.upper) / 2
        tracker.reset(q_cmd)
        step = tracker.step(q, force, q_ref, force_ref) - q_cmd
        update = tracker.predict_update(q[None], force[None], q_ref[None], force_ref[None])[0]
        assert np.all(np.isfinite(update)) and np.all(np.abs(update) <= 0.088)
        assert np.all(np.abs(step) <= 0.088 + 1e-12)
