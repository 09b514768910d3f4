"""ACT reference policy: loss, ensembling, branches, training, checkpoints, runtime."""
import math
import threading
from dataclasses import replace

import numpy as np
import pytest
import torch
from act_helpers import TINY, synthetic_demos, tiny_train_config

from reforce_core.act.checkpoint import ACTCheckpointError, load_act_checkpoint
from reforce_core.act.config import ACTConfig, ACTTrainConfig
from reforce_core.act.dataset import anchor_period_steps, anchors_of, history_indices, phase_features
from reforce_core.act.ensembling import TemporalEnsembler
from reforce_core.act.model import ACTPolicy, masked_chunk_loss
from reforce_core.act.normalization import fit_normalizer
from reforce_core.act.runtime import ACTReferencePolicy, ACTRuntime
from reforce_core.act.train import train_act


def test_config_is_validated():
    with pytest.raises(ValueError, match="multiple of attention_heads"):
        ACTConfig(model_width=30, attention_heads=4)
    with pytest.raises(ValueError, match="dropout"):
        ACTConfig(dropout=1.5)
    with pytest.raises(ValueError, match="device"):
        ACTTrainConfig(device="tpu")
    defaults = ACTConfig()
    assert (defaults.history_frames, defaults.chunk_length, defaults.context_widths) == (9, 32, (128, 128, 256))
    assert (defaults.model_width, defaults.decoder_layers, defaults.attention_heads,
            defaults.feedforward_width, defaults.dropout) == (256, 2, 4, 1024, 0.1)


def test_masked_loss_equals_hand_computed_value_on_a_padded_chunk():
    # One sample, chunk of 3 with the last position padding; 2 joints, 1 finger.
    q_pred = torch.tensor([[[1.0, 0.0], [2.0, 2.0], [100.0, 100.0]]])
    q_true = torch.tensor([[[0.0, 0.0], [0.0, 1.0], [0.0, 0.0]]])
    f_pred = torch.tensor([[[1.0], [3.0], [-50.0]]])
    f_true = torch.tensor([[[0.0], [1.0], [0.0]]])
    valid = torch.tensor([[1.0, 1.0, 0.0]])
    total, loss_q, loss_f = masked_chunk_loss(q_pred, q_true, f_pred, f_true, valid, lambda_force=1.0)
    # L_q: squared errors 1 + 0 (k=0) and 4 + 1 (k=1) over 2 valid positions x 2 joints = 6 / 4.
    # L_F: 1 (k=0) + 4 (k=1) over 2 valid positions x 1 finger = 5 / 2. Not divided by the chunk length 3.
    assert loss_q.item() == pytest.approx(6.0 / 4.0)
    assert loss_f.item() == pytest.approx(5.0 / 2.0)
    assert total.item() == pytest.approx(1.5 + 2.5)
    assert masked_chunk_loss(q_pred, q_true, f_pred, f_true, valid, 0.5)[0].item() == pytest.approx(1.5 + 1.25)


def test_ensembling_weights_recent_queries_more_and_matches_hand_computed_value():
    ens = TemporalEnsembler(chunk_length=32, recency=0.1)
    for query_step, value in ((0, 1.0), (10, 2.0), (20, 4.0)):
        chunk = np.full((32, 1), value)
        chunk[:, 0] += np.arange(32) * 0.01          # the offset within the chunk matters
        ens.add(query_step, chunk)
    steps, weights = ens.weights(25)
    assert steps == [0, 10, 20]
    assert weights[2] > weights[1] > weights[0]   # the newest query weighs most
    w = np.exp(-0.1 * np.array([2.0, 1.0, 0.0]))
    w /= w.sum()
    expected = w[0] * (1.0 + 0.25) + w[1] * (2.0 + 0.15) + w[2] * (4.0 + 0.05)
    assert ens.value(25)[0][0] == pytest.approx(expected)
    # LeRobot's default (oldest first) is the negative recency.
    old_first = TemporalEnsembler(32, recency=-0.01)
    for s in (0, 10, 20):
        old_first.add(s, np.zeros((32, 1)))
    assert np.argmax(old_first.weights(25)[1]) == 0
    # At step 33 the chunk queried at 0 has expired.
    assert ens.weights(33)[0] == [10, 20]


def test_force_branch_output_does_not_change_when_the_history_changes(hand_spec):
    torch.manual_seed(0)
    policy = ACTPolicy(hand_spec.n_joints, hand_spec.n_fingers, replace(TINY, dropout=0.1)).eval()
    phase = torch.as_tensor(phase_features(np.array([0.3])), dtype=torch.float32)
    h1 = torch.randn(1, TINY.history_frames, hand_spec.n_joints)
    h2 = h1 + 5.0 * torch.randn_like(h1)
    with torch.no_grad():
        q1, f1 = policy(h1, phase)
        q2, f2 = policy(h2, phase)
    assert torch.equal(f1, f2)
    assert not torch.allclose(q1, q2)          # the motion branch does see the history
    assert q1.shape == (1, TINY.chunk_length, hand_spec.n_joints)
    assert f1.shape == (1, TINY.chunk_length, hand_spec.n_fingers)


def test_anchors_at_ten_hz_with_padding_masked(hand_spec):
    demo = synthetic_demos(hand_spec, count=1, steps=45)[0]
    assert anchor_period_steps(100.0, 10.0) == 10
    batch = anchors_of(demo, TINY, period_steps=10, offset=3)
    assert len(batch) == 5                                 # t = 3, 13, 23, 33, 43
    np.testing.assert_array_equal(history_indices(3, TINY), [1, 2, 3])
    np.testing.assert_array_equal(history_indices(0, TINY), [0, 0, 0])
    assert batch.valid[-1].tolist() == [True, True] + [False] * 6   # t = 43: steps 43, 44 exist
    np.testing.assert_allclose(batch.q_target[-1, -1], demo.q_ref[-1])
    assert batch.phase[0, 0] == pytest.approx(3 / 44)


def test_force_normalisation_is_log_then_z_and_inverts(hand_spec):
    demos = synthetic_demos(hand_spec)
    norm = fit_normalizer([d.q_ref for d in demos], [d.force_ref for d in demos], 0.1)
    force = demos[1].force_ref
    np.testing.assert_allclose(norm.unstandardize_forces(norm.standardize_forces(force)), force, atol=1e-9)
    y = norm.standardize_forces(np.concatenate([d.force_ref for d in demos]))
    np.testing.assert_allclose(y.mean(axis=0), 0.0, atol=1e-9)
    q = np.concatenate([d.q_ref for d in demos])
    np.testing.assert_allclose(norm.standardize_joints(q).mean(axis=0), 0.0, atol=1e-9)


@pytest.fixture(scope="module")
def overfit_run(tmp_path_factory, hand_spec):
    demos = synthetic_demos(hand_spec, count=3)
    run = tmp_path_factory.mktemp("act_run")
    result = train_act(demos, "toy_task", hand_spec, run, tiny_train_config(epochs=150), progress=False)
    return demos, result


def test_a_tiny_policy_overfits_three_demonstrations(overfit_run, hand_spec):
    demos, result = overfit_run
    history = result.history
    assert history["loss"][-1] < 0.05 * history["loss"][0]
    policy = ACTReferencePolicy.from_checkpoint(result.checkpoint, task="toy_task", spec=hand_spec)
    demo = demos[1]
    t = 20
    frames = demo.q_ref[history_indices(t, policy.config)]
    q_chunk, f_chunk = policy.query(frames, t / (demo.n_steps - 1))
    span = hand_spec.upper - hand_spec.lower
    assert np.max(np.abs(q_chunk - demo.q_ref[t:t + 8]) / span) < 0.05
    assert np.max(np.abs(f_chunk - demo.force_ref[t:t + 8])) < 0.15
    assert (result.run_dir / "loss.png").stat().st_size > 0


def test_checkpoint_is_self_describing(overfit_run, hand_spec):
    _, result = overfit_run
    payload = load_act_checkpoint(result.checkpoint)
    assert payload["task"] == "toy_task"
    assert payload["hand_spec_hash"] == hand_spec.hash
    assert payload["model_config"]["chunk_length"] == TINY.chunk_length
    assert set(payload["normalization"]) >= {"joint_mean", "log_force_mean", "force_log_scale_n"}
    summary = payload["dataset_summary"]
    assert summary["demonstrations"] == 3
    assert summary["nominal_duration_s"] == pytest.approx(59 / 100.0)
    assert summary["timeline_fractions"]["squeeze_end"] == pytest.approx(0.3)
    assert payload["package_version"]


def test_checkpoint_for_another_task_or_hand_is_refused_naming_both(overfit_run, hand_spec):
    _, result = overfit_run
    with pytest.raises(ACTCheckpointError, match=r"task 'toy_task', not for task 'tongs'"):
        load_act_checkpoint(result.checkpoint, task="tongs")
    other = replace(hand_spec, name="other_hand", upper=hand_spec.upper * 0.9)
    with pytest.raises(ACTCheckpointError) as info:
        load_act_checkpoint(result.checkpoint, spec=other)
    message = str(info.value)
    assert f"hand '{hand_spec.name}'" in message and "hand 'other_hand'" in message
    assert hand_spec.hash[:12] in message and other.hash[:12] in message
    bad = result.run_dir / "not_a_checkpoint.pt"
    bad.write_bytes(b"garbage")
    with pytest.raises(ACTCheckpointError, match="not a readable ACT checkpoint"):
        load_act_checkpoint(bad)


def test_runtime_queries_at_ten_hz_and_the_phase_saturates(overfit_run, hand_spec):
    demos, result = overfit_run
    policy = ACTReferencePolicy.from_checkpoint(result.checkpoint, spec=hand_spec)
    runtime = ACTRuntime(policy, control_rate_hz=100.0, query_rate_hz=10.0, nominal_duration_s=0.5)
    runtime.reset(demos[0].q_ref[0], start_s=0.0)
    queried = []
    for t in range(80):
        runtime.observe(demos[0].q_ref[min(t, 59)])
        tick = runtime.tick(t / 100.0)
        queried.append(tick.queried)
        assert np.all(tick.q_ref >= hand_spec.lower) and np.all(tick.q_ref <= hand_spec.upper)
        assert np.all(tick.force_ref >= 0.0)
    assert [t for t, q in enumerate(queried) if q] == list(range(0, 80, 10))
    assert runtime.phase(0.25) == pytest.approx(0.5)
    assert runtime.phase(0.75) == 1.0
    # Ticks that come late skip query slots: a missed deadline per skipped slot.
    before = runtime.missed_deadlines
    runtime.observe(demos[0].q_ref[0])
    runtime.tick(1.05)    # the slots at 0.8, 0.9 and 1.0 s were due: two skipped
    assert runtime.missed_deadlines - before >= 2


def test_a_history_with_nan_holds_the_last_reference(overfit_run, hand_spec):
    demos, result = overfit_run
    policy = ACTReferencePolicy.from_checkpoint(result.checkpoint, spec=hand_spec)
    runtime = ACTRuntime(policy, control_rate_hz=100.0, query_rate_hz=10.0)
    runtime.reset(demos[0].q_ref[0], start_s=0.0)
    for t in range(15):
        runtime.observe(demos[0].q_ref[t])
        last = runtime.tick(t / 100.0)
    bad = demos[0].q_ref[15].copy()
    bad[2] = math.nan
    assert runtime.observe(bad) is False
    queries = runtime.queries
    for t in range(15, 30):       # a query slot (t = 20) passes while the input is bad
        held = runtime.tick(t / 100.0)
        assert held.holding and "non-finite" in held.reason
        np.testing.assert_array_equal(held.q_ref, last.q_ref)
        np.testing.assert_array_equal(held.force_ref, last.force_ref)
    assert runtime.queries == queries and runtime.refused_inputs == 1
    with pytest.raises(ValueError, match="non-finite"):
        policy.query(np.full((TINY.history_frames, hand_spec.n_joints), math.nan), 0.5)
    assert runtime.observe(demos[0].q_ref[30]) is True
    assert not runtime.tick(0.30).holding


class GatedPolicy(ACTReferencePolicy):
    """The trained policy whose query waits until the test opens its gate: a query as slow as the test wants."""

    def __init__(self, payload, spec):
        super().__init__(payload, spec=spec)
        self.gate = threading.Event()

    def query(self, history, tau):
        assert self.gate.wait(timeout=30), "the test never opened the gate"
        return super().query(history, tau)


def test_background_query_never_blocks_the_tick_and_lands_its_chunk_at_its_anchor(overfit_run, hand_spec):
    demos, result = overfit_run
    payload = load_act_checkpoint(result.checkpoint, spec=hand_spec)
    gated = GatedPolicy(payload, hand_spec)
    background = ACTRuntime(gated, control_rate_hz=100.0, query_rate_hz=10.0, background_query=True)
    foreground = ACTRuntime(ACTReferencePolicy(payload, spec=hand_spec), control_rate_hz=100.0, query_rate_hz=10.0)
    q = demos[0].q_ref
    try:
        for runtime in (background, foreground):
            runtime.reset(q[0], start_s=0.0)
        # Step 0: the query is asked for and still runs; no chunk yet, so no reference (and the tick returned).
        background.observe(q[0])
        first = background.tick(0.0)
        assert first.q_ref is None and first.holding and background.query_running
        foreground.observe(q[0])
        foreground.tick(0.0)
        for t in (1, 2):                      # ticks go on while the network is busy
            background.observe(q[t])
            assert background.tick(t / 100.0).q_ref is None
            foreground.observe(q[t])
            foreground.tick(t / 100.0)
        gated.gate.set()
        assert background.wait_for_query(timeout_s=30)
        background.observe(q[3])
        landed = background.tick(0.03)        # the chunk asked for at step 0 joins, anchored at step 0
        foreground.observe(q[3])
        expected = foreground.tick(0.03)
        assert landed.queried and not landed.holding and background.queries == 1
        np.testing.assert_allclose(landed.q_ref, expected.q_ref, atol=1e-6)
        np.testing.assert_allclose(landed.force_ref, expected.force_ref, atol=1e-6)
        # A slot that comes due while the previous query still runs is skipped, counted, and the
        # reference goes on from the chunks already in.
        gated.gate.clear()
        for t in range(4, 10):
            background.observe(q[t])
            background.tick(t / 100.0)
        background.observe(q[10])
        asked = background.tick(0.10)          # the step-10 query starts and blocks
        assert background.query_running and asked.q_ref is not None
        before = background.missed_deadlines
        for t in range(11, 21):
            background.observe(q[t])
            tick = background.tick(t / 100.0)
            assert tick.q_ref is not None and np.all(np.isfinite(tick.q_ref))
        assert background.missed_deadlines == before + 1     # the slot at step 20 was skipped
        assert background.queries == 1
        gated.gate.set()
    finally:
        gated.gate.set()
        background.close()
    stats = background.stats()
    assert stats["background_query"] is True and stats["missed_deadlines"] == 1
