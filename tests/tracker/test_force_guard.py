"""The runtime force guard: hand-computed on a batch, and inside ReForceController from the checkpoint."""
import numpy as np
import pytest
import torch

from reforce_core.controllers.base import Observation, ObservationBatch, Reference, ReferenceBatch
from reforce_core.controllers.reforce import ReForceController
from reforce_core.tracker.checkpoint import load_checkpoint, save_checkpoint
from reforce_core.tracker.force_guard import ForceGuard, ForceGuardConfig


def test_the_guard_stops_only_over_force_fingers_from_closing(hand_spec):
    guard = ForceGuard(ForceGuardConfig(margin_n=0.5, backoff_rad=0.01), hand_spec)
    previous = np.zeros((2, hand_spec.n_joints))
    wanted = np.full((2, hand_spec.n_joints), 0.05)      # the policy closes every joint by 0.05 rad
    force = np.zeros((2, hand_spec.n_fingers))
    force_ref = np.zeros((2, hand_spec.n_fingers))
    force[0, 0] = 0.6                                     # thumb of episode 0: 0.6 > 0 + 0.5
    force[1, 1] = 0.4                                     # index of episode 1: within the margin
    guarded, over = guard.apply(wanted, previous, force, force_ref)
    assert over.tolist() == [[True, False, False, False, False], [False] * 5]
    thumb = list(hand_spec.finger_joint_indices[0])
    for j in range(hand_spec.n_joints):
        expected = -0.01 if (j in thumb and hand_spec.flexion_mask[j]) else 0.05
        assert guarded[0, j] == pytest.approx(expected)
    np.testing.assert_array_equal(guarded[1], wanted[1])
    # A missing reading (NaN) never triggers it.
    force[0, 0] = np.nan
    assert not guard.apply(wanted, previous, force, force_ref)[1].any()
    with pytest.raises(ValueError, match="margin_n"):
        ForceGuardConfig(margin_n=-1.0)


def test_the_checkpoints_runtime_setting_turns_the_guard_on_in_both_paths(tiny_run, hand_spec, tmp_path):
    torch.set_num_threads(1)
    payload = load_checkpoint(tiny_run.final_checkpoint)
    payload["runtime_settings"] = {"force_guard": {"margin_n": 0.3, "backoff_rad": 0.02}}
    guarded_path = save_checkpoint(tmp_path / "guarded.pt", payload)
    plain = ReForceController.from_checkpoint(tiny_run.final_checkpoint, hand_spec)
    guarded = ReForceController.from_checkpoint(guarded_path, hand_spec)
    assert plain.force_guard is None and guarded.force_guard == ForceGuardConfig(0.3, 0.02)
    assert ReForceController.from_checkpoint(guarded_path, hand_spec, force_guard="off").force_guard is None
    q0 = hand_spec.clip(np.zeros(hand_spec.n_joints))
    force = np.full(hand_spec.n_fingers, 2.0)            # every finger 2 N above a zero reference
    force_ref = np.zeros(hand_spec.n_fingers)
    q_ref = hand_spec.clip(q0 + 0.3 * hand_spec.flexion_mask)   # a reference that asks to close
    flex = hand_spec.flexion_mask.astype(bool)
    guarded.reset(q0)
    single = guarded.step(Observation(q0, force, 0.0), Reference(q_ref, force_ref))
    assert np.all(single[flex] <= hand_spec.clip(q0 - 0.02)[flex] + 1e-12)
    guarded.reset_batch(q0[None].repeat(2, 0))
    batch = guarded.step_batch(ObservationBatch(q0[None].repeat(2, 0), force[None].repeat(2, 0), np.zeros(2)),
                               ReferenceBatch(q_ref[None].repeat(2, 0), force_ref[None].repeat(2, 0)))
    np.testing.assert_allclose(batch[0], single, atol=1e-6)   # float32 policy on both paths
    np.testing.assert_allclose(guarded.tracker.q_cmd, single)
