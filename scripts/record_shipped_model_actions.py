"""Record tests/tracker/data/shipped_model_actions.npz for the model in models/reforce_default.pt.

Run once when a new model ships (and only then): it keeps the golden file's input stream and replaces
the commands and updates with what the current runtime computes from it, with one BLAS thread as the
tests run. tests/tracker/test_shipped_model.py then fails on any change that moves an action.
    .venv/bin/python scripts/record_shipped_model_actions.py
"""
from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from reforce_core.controllers.base import ObservationBatch, ReferenceBatch  # noqa: E402
from reforce_core.controllers.reforce import ReForceController  # noqa: E402
from reforce_core.controllers.registry import default_checkpoint_path  # noqa: E402
from reforce_core.hand import load_hand_spec  # noqa: E402
from reforce_core.tracker.runtime import ReForceTracker  # noqa: E402

GOLDEN = Path(__file__).resolve().parents[1] / "tests" / "tracker" / "data" / "shipped_model_actions.npz"


def main() -> None:
    torch.set_num_threads(1)
    spec = load_hand_spec()
    stream = np.load(GOLDEN)
    q_obs, force, q_ref, force_ref = (stream[k] for k in ("q_obs", "force", "q_ref", "force_ref"))
    steps, batch = q_obs.shape[:2]
    tracker = ReForceTracker.from_checkpoint(default_checkpoint_path(), hand_spec=spec)
    tracker.reset(q_obs[0, 0])
    single = np.stack([tracker.step(q_obs[t, 0], force[t, 0], q_ref[t, 0], force_ref[t, 0]) for t in range(steps)])
    update = tracker.predict_update(q_obs.reshape(-1, spec.n_joints), force.reshape(-1, spec.n_fingers),
                                    q_ref.reshape(-1, spec.n_joints), force_ref.reshape(-1, spec.n_fingers))
    controller = ReForceController.from_checkpoint(default_checkpoint_path(), spec=spec, envelope="off")
    controller.reset_batch(q_obs[0])
    batched = np.stack([controller.step_batch(ObservationBatch(q=q_obs[t], force=force[t],
                                                               stamp_s=np.full(batch, 0.01 * t)),
                                              ReferenceBatch(q=q_ref[t], force=force_ref[t])) for t in range(steps)])
    np.savez(GOLDEN, q_obs=q_obs, force=force, q_ref=q_ref, force_ref=force_ref, single_step_commands=single,
             predicted_updates=update, batched_commands=batched)
    print(f"wrote {GOLDEN} for {default_checkpoint_path()}")


if __name__ == "__main__":
    main()
