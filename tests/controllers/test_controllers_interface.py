"""Replay and admittance behind the shared Controller interface, and the registry."""
import numpy as np
import pytest

from reforce_core.controllers import Observation, ObservationBatch, Reference, ReferenceBatch, make_controller
from reforce_core.controllers.admittance_rule import AdmittanceGains


def test_unknown_controller_lists_the_valid_ones(hand_spec):
    with pytest.raises(ValueError, match="replay, admittance, reforce"):
        make_controller("pid", hand_spec)


def test_replay_executes_the_reference_within_limits(hand_spec):
    replay = make_controller("replay", hand_spec)
    q_ref = hand_spec.upper + 0.3
    q_ref[0] = 0.5
    replay.reset(np.zeros(hand_spec.n_joints))
    out = replay.step(Observation(np.zeros(hand_spec.n_joints), np.zeros(hand_spec.n_fingers)),
                      Reference(q_ref, np.ones(hand_spec.n_fingers)))
    assert np.allclose(out, hand_spec.clip(q_ref))
    assert out[0] == 0.5


def test_admittance_command_is_bounded_per_step_and_within_limits(hand_spec):
    ctrl = make_controller("admittance", hand_spec, gains=AdmittanceGains(k_p=5.0, stiffness_n_per_m=20.0,
                                                                          mass_kg=0.01, damping_ns_per_m=2.0))
    q = hand_spec.clip(np.zeros(hand_spec.n_joints))
    ctrl.reset(q)
    previous = q
    rng = np.random.default_rng(0)
    for t in range(40):
        q_ref = hand_spec.lower + rng.random(hand_spec.n_joints) * (hand_spec.upper - hand_spec.lower)
        force_ref = rng.uniform(0, 20, hand_spec.n_fingers)       # huge force deficits
        out = ctrl.step(Observation(q, np.zeros(hand_spec.n_fingers), t * 0.01), Reference(q_ref, force_ref))
        assert np.all(out >= hand_spec.lower) and np.all(out <= hand_spec.upper)
        assert np.max(np.abs(out - previous)) <= 0.088 + 1e-12
        previous = out


def test_admittance_batch_equals_independent_episodes_and_leaves_inactive_rows_alone(hand_spec):
    # The batched law is the per-episode law: same commands to the bit, and a row marked inactive
    # keeps its state (episode 1 skips step 2, as its single-episode twin does).
    ctrl = make_controller("admittance", hand_spec)
    rng = np.random.default_rng(1)
    q0 = np.stack([hand_spec.clip(rng.uniform(0, 1, hand_spec.n_joints)) for _ in range(3)])
    obs = [[Observation(q0[b] + 0.01 * t, rng.uniform(0, 1, hand_spec.n_fingers)) for t in range(5)] for b in range(3)]
    refs = [[Reference(q0[b] + 0.02 * t, rng.uniform(0, 1, hand_spec.n_fingers)) for t in range(5)] for b in range(3)]
    skipped = {(1, 2)}
    single = []
    for b in range(3):
        c = make_controller("admittance", hand_spec)
        c.reset(q0[b])
        single.append([None if (b, t) in skipped else c.step(obs[b][t], refs[b][t]) for t in range(5)])
    ctrl.reset_batch(q0)
    for t in range(5):
        active = np.array([(b, t) not in skipped for b in range(3)])
        out = ctrl.step_batch(ObservationBatch.stack([obs[b][t] for b in range(3)]),
                              ReferenceBatch.stack([refs[b][t] for b in range(3)]), active)
        for b in range(3):
            if active[b]:
                assert np.array_equal(out[b], single[b][t])
            else:
                assert np.array_equal(out[b], hand_spec.clip(obs[b][t].q))
    assert not np.allclose(single[0][4], single[1][4])     # the episodes differ, so the check has teeth


def test_reforce_without_checkpoint_is_refused(hand_spec, tmp_path):
    with pytest.raises(FileNotFoundError, match="checkpoint"):
        make_controller("reforce", hand_spec, checkpoint=tmp_path / "missing.pt")
