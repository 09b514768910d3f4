"""The shipped model (models/reforce_default.pt) loads and gives exactly the actions it gave when it shipped.

``data/shipped_model_actions.npz`` holds a fixed input stream (4 streams x 60 steps: joints inside the
limits, forces 0-3 N with 10 % missing readings, references near the joints) and the commands and
updates the runtime computed from it at commit c790c2f, the code the model was trained with, with one
BLAS thread as every test process runs (tests/conftest.py; a batched matrix product split over more
threads rounds differently in the last bit). Any
change to the runtime, the checkpoint reader or the controller adapter that moves an action by more
than ACTION_TOLERANCE_RAD fails here. That tolerance is not zero because torch's float32 kernels differ
by CPU: on another machine of this project (24 Dec) the same code and weights gave actions up to 4e-8 rad
away from the recorded ones, a float32 rounding; a changed weight or rule moves them by orders of magnitude more (the policy's own actions: the reference envelope, a runtime layer, is off
here and checked on its own in test_reference_envelope.py). When a new model ships, `scripts/record_shipped_model_actions.py` re-records
the outputs for the same input stream.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from reforce_core.controllers.base import ObservationBatch, ReferenceBatch
from reforce_core.controllers.reforce import ReForceController
from reforce_core.controllers.registry import default_checkpoint_path
from reforce_core.tracker.checkpoint import load_checkpoint
from reforce_core.tracker.runtime import ReForceTracker
from reforce_core.tracker.runtime_settings import load_runtime_settings

GOLDEN = Path(__file__).parent / "data" / "shipped_model_actions.npz"
ACTION_TOLERANCE_RAD = 1e-6   # rad: float32 rounding across CPUs stays under 1e-7 here


def test_the_shipped_model_gives_the_actions_it_shipped_with(hand_spec):
    golden = np.load(GOLDEN)
    q_obs, force, q_ref, force_ref = golden["q_obs"], golden["force"], golden["q_ref"], golden["force_ref"]
    steps, batch = q_obs.shape[:2]
    tracker = ReForceTracker.from_checkpoint(default_checkpoint_path(), hand_spec=hand_spec)
    assert tracker.input_variant == "error_features"

    tracker.reset(q_obs[0, 0])
    single = np.stack([tracker.step(q_obs[t, 0], force[t, 0], q_ref[t, 0], force_ref[t, 0]) for t in range(steps)])
    np.testing.assert_allclose(single, golden["single_step_commands"], rtol=0, atol=ACTION_TOLERANCE_RAD)

    update = tracker.predict_update(q_obs.reshape(-1, hand_spec.n_joints), force.reshape(-1, hand_spec.n_fingers),
                                    q_ref.reshape(-1, hand_spec.n_joints), force_ref.reshape(-1, hand_spec.n_fingers))
    np.testing.assert_allclose(update, golden["predicted_updates"], rtol=0, atol=ACTION_TOLERANCE_RAD)

    controller = ReForceController.from_checkpoint(default_checkpoint_path(), spec=hand_spec, envelope="off")
    controller.reset_batch(q_obs[0])
    batched = np.stack([controller.step_batch(ObservationBatch(q=q_obs[t], force=force[t],
                                                               stamp_s=np.full(batch, 0.01 * t)),
                                              ReferenceBatch(q=q_ref[t], force=force_ref[t])) for t in range(steps)])
    np.testing.assert_allclose(batched, golden["batched_commands"], rtol=0, atol=ACTION_TOLERANCE_RAD)
    assert np.abs(golden["predicted_updates"]).max() > 0.01   # the stream exercises the policy, not just zeros


def test_the_shipped_model_carries_the_runtime_settings_of_its_config_file():
    """config/runtime/reforce_default.yaml is the one source of the shipped safety layers."""
    config = Path(__file__).resolve().parents[2] / "config" / "runtime" / "reforce_default.yaml"
    settings = load_checkpoint(default_checkpoint_path()).get("runtime_settings")
    assert settings == load_runtime_settings(config)
    assert settings["reference_envelope"] is not None
