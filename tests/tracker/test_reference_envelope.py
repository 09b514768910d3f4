"""The reference envelope: hand-computed on a batch, and inside ReForceController from the checkpoint."""
import numpy as np
import pytest
import torch

from reforce_core.controllers.base import Observation, ObservationBatch, Reference, ReferenceBatch
from reforce_core.controllers.reforce import ReForceController
from reforce_core.tracker.checkpoint import load_checkpoint, save_checkpoint
from reforce_core.tracker.reference_envelope import ReferenceEnvelope, ReferenceEnvelopeConfig

CONFIG = ReferenceEnvelopeConfig(lead_rate_rad=0.004, lag_rate_rad=0.003, excess_margin_n=0.3, free_space_n=0.1,
                                 free_space_leak=0.5)


def _flexion_of(spec, finger):
    return spec.finger_flexion_joints(finger)


def test_lead_and_lag_grow_at_most_their_rate_and_excess_force_may_open(hand_spec):
    envelope = ReferenceEnvelope(CONFIG, hand_spec)
    envelope.reset(3)
    q_ref = hand_spec.clip(np.full((3, hand_spec.n_joints), 0.5))
    force = np.full((3, hand_spec.n_fingers), 1.0)     # in contact: no free-space leak
    force_ref = np.full((3, hand_spec.n_fingers), 1.0)
    wanted = q_ref.copy()
    wanted[0] += 0.05                                   # episode 0: the policy runs 0.05 rad ahead of q*
    wanted[1] -= 0.05                                   # episode 1: 0.05 rad behind
    wanted[2] -= 0.05                                   # episode 2: behind, thumb 0.4 N over its reference
    force[2, 0] = force_ref[2, 0] + 0.4
    out = envelope.apply(wanted, q_ref, force, force_ref)
    flex = hand_spec.flexion_mask.astype(bool)
    np.testing.assert_allclose(out[0, flex], q_ref[0, flex] + 0.004)
    np.testing.assert_allclose(out[1, flex], q_ref[1, flex] - 0.003)
    thumb = _flexion_of(hand_spec, 0)
    others = [j for j in np.flatnonzero(flex) if j not in thumb]
    np.testing.assert_allclose(out[2, thumb], wanted[2, thumb])          # the over-force thumb opens freely
    np.testing.assert_allclose(out[2, others], q_ref[2, others] - 0.003)
    np.testing.assert_array_equal(out[:, ~flex], hand_spec.clip(wanted)[:, ~flex])   # only flexion joints
    # The next step grows from the residual reached: 0.004 + 0.004 ahead, 0.003 + 0.003 behind.
    out = envelope.apply(wanted, q_ref, force, force_ref)
    np.testing.assert_allclose(out[0, flex], q_ref[0, flex] + 0.008)
    np.testing.assert_allclose(out[1, flex], q_ref[1, flex] - 0.006)
    # A residual the policy gives back is not re-granted: the ceiling is max(previous, 0) + rate.
    out = envelope.apply(q_ref, q_ref, force, force_ref)
    np.testing.assert_allclose(out[0, flex], q_ref[0, flex])
    out = envelope.apply(wanted, q_ref, force, force_ref)
    np.testing.assert_allclose(out[0, flex], q_ref[0, flex] + 0.004)


def test_free_space_residual_decays_toward_the_reference(hand_spec):
    envelope = ReferenceEnvelope(CONFIG, hand_spec)
    envelope.reset(1)
    q_ref = hand_spec.clip(np.full((1, hand_spec.n_joints), 0.5))
    force = np.zeros((1, hand_spec.n_fingers))
    force_ref = np.zeros((1, hand_spec.n_fingers))
    force[0, 1] = np.nan                                 # a missing reading counts as 0 N: free space too
    force_ref[0, 2] = 0.5                                # the middle finger wants force: no leak
    flex = hand_spec.flexion_mask.astype(bool)
    wanted = q_ref + 0.05
    out = envelope.apply(wanted, q_ref, force, force_ref)
    middle = _flexion_of(hand_spec, 2)
    free = [j for j in np.flatnonzero(flex) if j not in middle]
    np.testing.assert_allclose(out[0, free], q_ref[0, free] + 0.5 * 0.004)   # lead-limited, then halved
    np.testing.assert_allclose(out[0, middle], q_ref[0, middle] + 0.004)
    out = envelope.apply(wanted, q_ref, force, force_ref)
    np.testing.assert_allclose(out[0, free], q_ref[0, free] + 0.5 * (0.002 + 0.004))


def test_commands_stay_inside_the_joint_limits_and_bad_configs_are_refused(hand_spec):
    envelope = ReferenceEnvelope(ReferenceEnvelopeConfig(lead_rate_rad=10.0), hand_spec)
    envelope.reset(1)
    q_ref = hand_spec.upper[None].copy()
    out = envelope.apply(q_ref + 1.0, q_ref, np.ones((1, hand_spec.n_fingers)), np.ones((1, hand_spec.n_fingers)))
    assert np.all(out <= hand_spec.upper) and np.all(out >= hand_spec.lower)
    with pytest.raises(ValueError, match="lead_rate_rad"):
        ReferenceEnvelopeConfig(lead_rate_rad=-0.1)
    with pytest.raises(ValueError, match="free_space_leak"):
        ReferenceEnvelopeConfig(free_space_leak=1.5)
    with pytest.raises(ValueError, match="unknown reference envelope field"):
        ReferenceEnvelopeConfig.from_dict({"lead_rate": 0.1})
    with pytest.raises(RuntimeError, match="reset"):
        ReferenceEnvelope(CONFIG, hand_spec).apply(q_ref, q_ref, np.ones((1, 5)), np.ones((1, 5)))


def test_the_checkpoints_runtime_setting_turns_the_envelope_on_in_both_paths(tiny_run, hand_spec, tmp_path):
    torch.set_num_threads(1)
    payload = load_checkpoint(tiny_run.final_checkpoint)
    payload["runtime_settings"] = {"reference_envelope": CONFIG.to_dict()}
    path = save_checkpoint(tmp_path / "enveloped.pt", payload)
    assert ReForceController.from_checkpoint(tiny_run.final_checkpoint, hand_spec).envelope is None
    controller = ReForceController.from_checkpoint(path, hand_spec)
    assert controller.envelope == CONFIG
    assert controller.runtime_settings()["reference_envelope"] == CONFIG.to_dict()
    assert ReForceController.from_checkpoint(path, hand_spec, envelope="off").envelope is None
    rng = np.random.default_rng(0)
    q0 = hand_spec.clip(np.zeros(hand_spec.n_joints))
    steps = [(hand_spec.clip(q0 + rng.uniform(0, 0.4, hand_spec.n_joints)), rng.uniform(0, 1, hand_spec.n_fingers),
              hand_spec.clip(q0 + rng.uniform(0.3, 0.35, hand_spec.n_joints)), rng.uniform(0, 1, hand_spec.n_fingers))
             for _ in range(20)]   # q* moves under the step bound between steps (that bound has its own test)
    controller.reset(q0)
    single = [controller.step(Observation(q, f, 0.0), Reference(qr, fr)) for q, f, qr, fr in steps]
    controller.reset_batch(q0[None].repeat(2, 0))
    for (q, f, qr, fr), expected in zip(steps, single):
        batch = controller.step_batch(ObservationBatch(q[None].repeat(2, 0), f[None].repeat(2, 0), np.zeros(2)),
                                      ReferenceBatch(qr[None].repeat(2, 0), fr[None].repeat(2, 0)))
        np.testing.assert_allclose(batch[0], expected, atol=1e-5)   # float32 policy on both paths
        np.testing.assert_allclose(batch[1], expected, atol=1e-5)
    # Every step stayed within the envelope's lead of its reference.
    flex = hand_spec.flexion_mask.astype(bool)
    residual = np.array([s - qr for s, (_, _, qr, _) in zip(single, steps)])[:, flex]
    assert np.all(residual <= 0.004 * np.arange(1, 21)[:, None] + 1e-9)


def test_the_yield_sees_the_observed_joints_in_both_controller_paths(tiny_run, hand_spec, tmp_path):
    """ReForceController hands the measured joints to the envelope in step and step_batch alike: a yield
    that fires on most steps gives the same commands on both paths, each inside its bound."""
    torch.set_num_threads(1)
    yielding = ReferenceEnvelopeConfig(**{**CONFIG.to_dict(), "yield_reference_below_n": 2.0, "yield_lead_rad": 0.01})
    payload = load_checkpoint(tiny_run.final_checkpoint)
    payload["runtime_settings"] = {"reference_envelope": yielding.to_dict()}
    controller = ReForceController.from_checkpoint(save_checkpoint(tmp_path / "yielding.pt", payload), hand_spec)
    rng = np.random.default_rng(1)
    q0 = hand_spec.clip(np.zeros(hand_spec.n_joints))
    steps = [(hand_spec.clip(q0 + rng.uniform(0, 0.4, hand_spec.n_joints)), rng.uniform(0.5, 1.5, hand_spec.n_fingers),
              hand_spec.clip(q0 + rng.uniform(0.3, 0.35, hand_spec.n_joints)), rng.uniform(0, 0.1, hand_spec.n_fingers))
             for _ in range(20)]   # every finger presses 0.5-1.5 N where under 0.1 N is wanted
    controller.reset(q0)
    single = [controller.step(Observation(q, f, 0.0), Reference(qr, fr)) for q, f, qr, fr in steps]
    controller.reset_batch(q0[None].repeat(2, 0))
    flex = hand_spec.flexion_mask.astype(bool)
    for (q, f, qr, fr), expected in zip(steps, single):
        batch = controller.step_batch(ObservationBatch(q[None].repeat(2, 0), f[None].repeat(2, 0), np.zeros(2)),
                                      ReferenceBatch(qr[None].repeat(2, 0), fr[None].repeat(2, 0)))
        np.testing.assert_allclose(batch, expected[None].repeat(2, 0), atol=1e-5)
        pressing = np.flatnonzero(f > fr + CONFIG.excess_margin_n)
        yielded = [j for finger in pressing for j in _flexion_of(hand_spec, finger)]   # their flexion joints
        assert np.all(expected[yielded] <= np.maximum(q[yielded] + 0.01, hand_spec.lower[yielded]) + 1e-9)
    # Off, the same steps command past the observed joints + 0.01 somewhere: the yield is what bounded them.
    payload["runtime_settings"] = {"reference_envelope": CONFIG.to_dict()}
    plain = ReForceController.from_checkpoint(save_checkpoint(tmp_path / "plain.pt", payload), hand_spec)
    plain.reset(q0)
    unbounded = [plain.step(Observation(q, f, 0.0), Reference(qr, fr)) for q, f, qr, fr in steps]
    assert any(np.any(c[flex] > q[flex] + 0.01 + 1e-6) for c, (q, _, _, _) in zip(unbounded, steps))


def test_the_command_never_moves_against_the_force_error(hand_spec):
    envelope = ReferenceEnvelope(CONFIG, hand_spec)
    envelope.reset(2)
    q_ref = hand_spec.clip(np.full((2, hand_spec.n_joints), 0.5))
    force_ref = np.full((2, hand_spec.n_fingers), 1.0)
    flex = hand_spec.flexion_mask.astype(bool)
    # Step 1 builds a residual of +0.004 (episode 0) and -0.003 (episode 1) at the reference force.
    first = envelope.apply(q_ref + np.array([[0.05], [-0.05]]), q_ref, force_ref.copy(), force_ref)
    np.testing.assert_allclose(first[:, flex] - q_ref[:, flex], np.array([[0.004], [-0.003]]).repeat(flex.sum(), 1))
    # Step 2: episode 0 is 0.1 N short (a deficit beyond 0.05 N) and the policy opens: held at +0.004.
    # Episode 1 is 0.4 N over (an excess beyond 0.3 N) and the policy closes: held at -0.003.
    force = force_ref.copy()
    force[0] -= 0.1
    force[1] += 0.4
    second = envelope.apply(q_ref + np.array([[-0.05], [0.05]]), q_ref, force, force_ref)
    np.testing.assert_allclose(second[:, flex] - q_ref[:, flex], np.array([[0.004], [-0.003]]).repeat(flex.sum(), 1))


def test_the_grip_margin_raises_only_references_above_free_space(hand_spec):
    envelope = ReferenceEnvelope(ReferenceEnvelopeConfig(grip_margin=0.1, free_space_n=0.1), hand_spec)
    np.testing.assert_allclose(envelope.grip_reference(np.array([0.0, 0.05, 0.1, 0.5, 2.0])),
                               [0.0, 0.05, 0.1, 0.55, 2.2])
    assert ReferenceEnvelope(CONFIG, hand_spec).grip_reference(np.array([0.5]))[0] == 0.5


def test_runtime_settings_files_are_validated(tmp_path):
    from reforce_core.tracker.runtime_settings import load_runtime_settings

    good = tmp_path / "good.yaml"
    good.write_text("force_guard: null\nreference_envelope: {lead_rate_rad: 0.002}\n")
    settings = load_runtime_settings(good)
    assert settings["force_guard"] is None
    assert settings["reference_envelope"] == ReferenceEnvelopeConfig(lead_rate_rad=0.002).to_dict()
    bad = tmp_path / "bad.yaml"
    bad.write_text("reference_envelope: {lead_rate_rad: -1}\n")
    with pytest.raises(ValueError, match="bad.yaml: reference_envelope: .*lead_rate_rad"):
        load_runtime_settings(bad)
    bad.write_text("force_cap: 1.0\n")
    with pytest.raises(ValueError, match="unknown runtime layer"):
        load_runtime_settings(bad)


def test_the_closing_gain_cap_closes_in_proportion_to_the_deficit_and_not_past_the_reference(hand_spec):
    capped = ReferenceEnvelopeConfig(lead_rate_rad=0.004, lag_rate_rad=0.004, excess_margin_n=0.3,
                                     free_space_n=0.1, free_space_leak=0.1, closing_gain_rad_per_n=0.002)
    envelope = ReferenceEnvelope(capped, hand_spec)
    envelope.reset(3)
    q_ref = hand_spec.clip(np.full((3, hand_spec.n_joints), 0.5))
    force_ref = np.full((3, hand_spec.n_fingers), 1.0)
    force = force_ref.copy()
    force[0] -= 0.5         # episode 0: 0.5 N short -> may close 0.002 * 0.5 = 0.001 rad this step
    force[1] += 0.1         # episode 1: 0.1 N over (inside the excess margin) -> may not close at all
    force[2] -= 5.0         # episode 2: 5 N short -> the cap (0.01 rad) is above the lead rate (0.004)
    flex = hand_spec.flexion_mask.astype(bool)
    out = envelope.apply(q_ref + 0.05, q_ref, force, force_ref)
    residual = out[:, flex] - q_ref[:, flex]
    np.testing.assert_allclose(residual[0], 0.001)
    np.testing.assert_allclose(residual[1], 0.0)
    np.testing.assert_allclose(residual[2], 0.004)
    # Opening is not capped: with the same forces, a policy that backs off 0.003 rad gets it.
    out = envelope.apply(q_ref - 0.003, q_ref, force, force_ref)
    np.testing.assert_allclose(out[1, flex] - q_ref[1, flex], -0.003)
    # The default (0) is no cap: the same first step leads by the full lead rate.
    free = ReferenceEnvelope(ReferenceEnvelopeConfig(), hand_spec)
    free.reset(1)
    out = free.apply(q_ref[:1] + 0.05, q_ref[:1], force[1:2], force_ref[1:2])
    np.testing.assert_allclose(out[0, flex] - q_ref[0, flex], ReferenceEnvelopeConfig().lead_rate_rad)


def _rule_config(**rule) -> ReferenceEnvelopeConfig:
    """The rate-and-direction envelope every single-rule test starts from (no free-space leak), with ``rule``'s
    fields on top."""
    return ReferenceEnvelopeConfig(lead_rate_rad=0.004, lag_rate_rad=0.004, excess_margin_n=0.3,
                                   deficit_margin_n=0.05, free_space_n=0.1, free_space_leak=0.0, **rule)


def _assert_flexion_residuals(out, q_ref, flex, expected):
    """Each row's flexion residual out - q* (rad) equals its expected value."""
    for row, value in enumerate(expected):
        np.testing.assert_allclose(out[row, flex] - q_ref[row, flex], value)


def test_the_opening_gain_cap_opens_a_held_finger_in_proportion_to_its_excess(hand_spec):
    capped = _rule_config(opening_gain_rad_per_n=0.01, opening_cap_after_steps=2)
    envelope = ReferenceEnvelope(capped, hand_spec)
    envelope.reset(4)
    flex = hand_spec.flexion_mask.astype(bool)
    q_ref = hand_spec.clip(np.full((4, hand_spec.n_joints), 0.5))
    force_ref = np.full((4, hand_spec.n_fingers), 1.0)
    force = force_ref.copy()
    force[0] += 2.0     # episode 0: 2 N over -> may open 0.01 * 2 = 0.02 rad per step once held
    force[1] += 0.5     # episode 1: 0.5 N over -> 0.005 rad
    force[2] = 0.0      # episode 2: no contact (F* 1 N: a deficit, which may not open anyway)
    force[3] += 0.2     # episode 3: 0.2 N over, inside the excess margin: rule 2's 0.004 rad, then 0.002
    # Step 1: one step in contact, not yet held (2 steps needed): rule 2 alone. Episodes 0 and 1 are in
    # excess (back off freely, the whole 0.1 rad), episode 3 inside the margin (the lag rate).
    out = envelope.apply(q_ref - 0.1, q_ref, force, force_ref)
    _assert_flexion_residuals(out, q_ref, flex, [-0.1, -0.1, 0.0, -0.004])
    # Step 2: held now; the policy backs off another 0.1 rad: each finger in contact opens in proportion
    # to its excess.
    out = envelope.apply(out - 0.1, q_ref, force, force_ref)
    _assert_flexion_residuals(out, q_ref, flex, [-0.12, -0.105, 0.0, -0.006])
    # The hold is latched: a finger that lost contact for a step is capped again as soon as it touches.
    touch = force.copy()
    touch[0] = 0.0
    envelope.apply(out, q_ref, touch, force_ref)
    again = envelope.apply(out - 0.1, q_ref, force, force_ref)
    np.testing.assert_allclose(again[0, flex] - q_ref[0, flex], -0.14)
    # A light grip (F* under opening_cap_above_n) is not capped: the same held finger backs off freely.
    light = ReferenceEnvelope(ReferenceEnvelopeConfig(**{**capped.to_dict(), "opening_cap_above_n": 1.5}), hand_spec)
    light.reset(1)
    for k in range(3):   # held after 2 steps, but F* 1 N < 1.5 N: 0.1 rad more each step, uncapped
        light_out = light.apply(q_ref[:1] - 0.1 * (k + 1), q_ref[:1], force[:1], force_ref[:1])
    np.testing.assert_allclose(light_out[0, flex] - q_ref[0, flex], -0.3)
    # Off (the default, 0): the 2 N excess lets the policy back off the whole 0.1 rad at once.
    free = ReferenceEnvelope(ReferenceEnvelopeConfig(), hand_spec)
    free.reset(1)
    out = free.apply(q_ref[:1] - 0.1, q_ref[:1], force[:1], force_ref[:1])
    np.testing.assert_allclose(out[0, flex] - q_ref[0, flex], -0.1)


def test_the_force_ceiling_backs_a_finger_off_above_it_whatever_the_other_rules_allow(hand_spec):
    ceiling = _rule_config(opening_gain_rad_per_n=0.001, opening_cap_after_steps=2,
                           force_ceiling_n=2.5, ceiling_backoff_rad=0.01)
    envelope = ReferenceEnvelope(ceiling, hand_spec)
    envelope.reset(4)
    flex = hand_spec.flexion_mask.astype(bool)
    q_ref = hand_spec.clip(np.full((4, hand_spec.n_joints), 0.5))
    force = np.array([2.7, 2.7, 2.4, 3.5])[:, None].repeat(hand_spec.n_fingers, axis=1)
    force_ref = np.array([2.6, 3.0, 2.6, 1.0])[:, None].repeat(hand_spec.n_fingers, axis=1)
    # Row 0: over the ceiling, inside the excess margin (rule 2 would let it close at the lead rate).
    # Row 1: over the ceiling but under F* (rule 3 would forbid opening). Row 2: under the ceiling,
    # a deficit: the lead rate. Row 3: far over; the policy opens 0.1 rad, which the ceiling allows.
    wanted = q_ref + np.array([0.05, 0.05, 0.05, -0.1])[:, None]
    out = envelope.apply(wanted, q_ref, force, force_ref)
    _assert_flexion_residuals(out, q_ref, flex, [-0.01, -0.01, 0.004, -0.1])
    # Step 2: rows 0 and 1 back off another 0.01 rad; row 2 leads on; row 3 is held now, and the
    # opening-gain cap (0.001 rad per N of its 2.5 N excess) would allow 0.0025 rad: the ceiling's 0.01.
    wanted = out + np.array([0.05, 0.05, 0.05, -0.1])[:, None]
    out = envelope.apply(wanted, q_ref, force, force_ref)
    _assert_flexion_residuals(out, q_ref, flex, [-0.02, -0.02, 0.008, -0.11])
    # Off (the default, 0): row 0 closes at the lead rate.
    off = ReferenceEnvelope(ReferenceEnvelopeConfig(**{**ceiling.to_dict(), "force_ceiling_n": 0.0}), hand_spec)
    off.reset(1)
    out = off.apply(q_ref[:1] + 0.05, q_ref[:1], force[:1], force_ref[:1])
    np.testing.assert_allclose(out[0, flex] - q_ref[0, flex], 0.004)


def test_the_ceiling_looks_ahead_on_a_rising_force(hand_spec):
    """Hand-computed, ceiling 2.5 N (back-off 0.01 rad) looking 3 steps ahead (back-off 0.003 rad): row 0 rises
    1.6 -> 2.0 N, predicted 2.0 + 3 x 0.4 = 3.2 N, over the ceiling: it backs off 0.003 rad although its
    measured force is under it and it is in a deficit. Row 1 rises
    1.6 -> 1.7 N (predicted 2.0 N): the lead rate. Row 2 falls 2.6 -> 2.4 N (no rise, predicted 2.4 N): the
    lead rate. Row 3 holds 2.6 N: over the ceiling as without the look-ahead. On the first step there is no
    rise yet, and get_state / set_state carry the last reading, so a redone step sees the same rise."""
    config = _rule_config(force_ceiling_n=2.5, ceiling_backoff_rad=0.01, ceiling_lookahead_steps=3,
                          ceiling_lookahead_backoff_rad=0.003)
    envelope = ReferenceEnvelope(config, hand_spec)
    envelope.reset(4)
    flex = hand_spec.flexion_mask.astype(bool)
    q_ref = hand_spec.clip(np.full((4, hand_spec.n_joints), 0.5))
    force_ref = np.full((4, hand_spec.n_fingers), 3.0)                 # a deficit everywhere: the policy closes
    before = np.array([1.6, 1.6, 2.6, 2.6])[:, None].repeat(hand_spec.n_fingers, axis=1)
    now = np.array([2.0, 1.7, 2.4, 2.6])[:, None].repeat(hand_spec.n_fingers, axis=1)
    out = envelope.apply(q_ref + 0.05, q_ref, before, force_ref)
    _assert_flexion_residuals(out, q_ref, flex, [0.004, 0.004, -0.01, -0.01])   # no rise on the first step
    state = envelope.get_state()
    out = envelope.apply(out + 0.05, q_ref, now, force_ref)
    _assert_flexion_residuals(out, q_ref, flex, [0.001, 0.008, 0.004, -0.02])
    envelope.set_state(state)                                                    # the same step again
    again = envelope.apply(q_ref + np.array([0.004, 0.004, -0.01, -0.01])[:, None] + 0.05, q_ref, now, force_ref)
    np.testing.assert_allclose(again[:, flex], out[:, flex])
    without = ReferenceEnvelope(ReferenceEnvelopeConfig(**{**config.to_dict(), "ceiling_lookahead_steps": 0.0}),
                                hand_spec)
    without.reset(4)
    without.apply(q_ref + 0.05, q_ref, before, force_ref)
    out = without.apply(q_ref + 0.1, q_ref, now, force_ref)
    _assert_flexion_residuals(out, q_ref, flex, [0.008, 0.008, 0.004, -0.02])


def test_a_finger_that_loses_a_held_contact_closes_back_to_q_star_at_the_regrip_rate(hand_spec):
    regrip = ReferenceEnvelopeConfig(lead_rate_rad=0.004, lag_rate_rad=0.05, excess_margin_n=0.3,
                                     deficit_margin_n=0.05, free_space_n=0.1, free_space_leak=0.0,
                                     regrip_rate_rad=0.01, regrip_after_steps=2)
    envelope = ReferenceEnvelope(regrip, hand_spec)
    envelope.reset(4)
    without = ReferenceEnvelope(ReferenceEnvelopeConfig(**{**regrip.to_dict(), "regrip_rate_rad": 0.0}), hand_spec)
    without.reset(4)
    flex = hand_spec.flexion_mask.astype(bool)
    q_ref = hand_spec.clip(np.full((4, hand_spec.n_joints), 0.5))
    wanted = q_ref + np.array([-0.03, -0.03, -0.03, 0.02])[:, None]   # the policy keeps these residuals
    # Row 0: in contact for 2 steps (gripped), then its force is gone while F* still asks for 1 N.
    # Row 1: in contact for 1 step only (never gripped). Row 2: gripped, then F* goes to free space
    # too (the free-space rule, not the regrip). Row 3: gripped, ahead of q*: nothing to regrip.
    touch_steps = np.array([2, 1, 2, 2])
    force_ref_late = np.array([1.0, 1.0, 0.05, 1.0])
    expected_row0 = [-0.03, -0.03, -0.02, -0.01, 0.0, 0.0]
    for step, row0 in enumerate(expected_row0):
        touching = step < touch_steps
        force = np.where(touching, 1.0, 0.0)[:, None].repeat(hand_spec.n_fingers, axis=1)
        force_ref = np.where(touching, 1.0, force_ref_late)[:, None].repeat(hand_spec.n_fingers, axis=1)
        out = envelope.apply(wanted, q_ref, force, force_ref)
        reference = without.apply(wanted, q_ref, force, force_ref)
        np.testing.assert_allclose(out[0, flex] - q_ref[0, flex], row0, atol=1e-12)
        np.testing.assert_allclose(out[1:], reference[1:])                 # the other rows: as with it off
    np.testing.assert_allclose(reference[0, flex] - q_ref[0, flex], -0.03)  # off: the lost finger stays open
    # With regrip_below_fraction 0.5 a gripped finger that still touches at 0.4 N of its 1 N has lost
    # its contact too; at 0.6 N it has not.
    partial = ReferenceEnvelope(ReferenceEnvelopeConfig(**{**regrip.to_dict(), "regrip_below_fraction": 0.5}), hand_spec)
    partial.reset(2)
    force_ref = np.ones((2, hand_spec.n_fingers))
    for force_now, expected in ((np.array([1.0, 1.0]), [-0.03, -0.03]), (np.array([1.0, 1.0]), [-0.03, -0.03]),
                                (np.array([0.4, 0.6]), [-0.02, -0.03])):
        force = force_now[:, None].repeat(hand_spec.n_fingers, axis=1)
        out = partial.apply(wanted[:2], q_ref[:2], force, force_ref)
        _assert_flexion_residuals(out, q_ref[:2], flex, expected)
    with pytest.raises(ValueError, match="regrip_below_fraction"):
        ReferenceEnvelopeConfig(regrip_below_fraction=1.5)


def test_non_flexion_joints_follow_the_reference_with_the_leak(hand_spec):
    flex = hand_spec.flexion_mask.astype(bool)
    q_ref = ((hand_spec.lower + hand_spec.upper) / 2)[None]     # mid-range: no joint limit in the way
    force = np.full((1, hand_spec.n_fingers), 1.0)
    wanted = q_ref + 0.02          # the policy moves every joint 0.02 rad off q*
    for leak, kept in ((0.0, 0.02), (0.25, 0.015), (1.0, 0.0)):
        envelope = ReferenceEnvelope(ReferenceEnvelopeConfig(lead_rate_rad=0.05, non_flexion_leak=leak), hand_spec)
        envelope.reset(1)
        out = envelope.apply(wanted, q_ref, force, force)
        np.testing.assert_allclose(out[0, ~flex] - q_ref[0, ~flex], kept)    # thumb and index bend
        np.testing.assert_allclose(out[0, flex] - q_ref[0, flex], 0.02)      # flexion: rules 1-5 only
    with pytest.raises(ValueError, match="non_flexion_leak"):
        ReferenceEnvelopeConfig(non_flexion_leak=1.5)


def test_the_step_bound_follows_a_jumping_reference_at_the_trackers_rate(hand_spec):
    """A reference that jumps 0.4 rad in one step (a jittery retargeted human q*) is followed at most
    max_step_rad per step, flexion joints and pinned non-flexion joints alike; the state continues from the
    bounded command."""
    config = ReferenceEnvelopeConfig(lead_rate_rad=0.005, lag_rate_rad=0.005, non_flexion_leak=1.0)
    envelope = ReferenceEnvelope(config, hand_spec)
    envelope.reset(1)
    mid = ((hand_spec.lower + hand_spec.upper) / 2)[None]
    force = np.full((1, hand_spec.n_fingers), 1.0)
    jumped = hand_spec.clip(mid + 0.4)                            # every joint up to 0.4 rad toward its upper limit
    assert np.all(jumped - mid > 0.088)
    out = envelope.apply(mid, jumped, force, force, previous_command=mid, max_step_rad=0.088)
    np.testing.assert_allclose(out - mid, 0.088)
    # Without the bound the same step lands on q* (lag rule and pin): the bound is what held it back.
    free = ReferenceEnvelope(config, hand_spec)
    free.reset(1)
    np.testing.assert_allclose(free.apply(mid, jumped, force, force)[0, ~hand_spec.flexion_mask.astype(bool)],
                               jumped[0, ~hand_spec.flexion_mask.astype(bool)])
    # The residual kept is that of the bounded command, so the next step goes on from there: the pinned
    # joints go on toward q* at the bound, and the flexion joints, whose policy now holds still, stay
    # (their residual is the one reached, and rule 2 only bounds how fast it may fall).
    state = envelope.get_state()
    np.testing.assert_allclose(state["residual"], out - jumped)
    flex = hand_spec.flexion_mask.astype(bool)
    again = envelope.apply(out, jumped, force, force, previous_command=out, max_step_rad=0.088)
    np.testing.assert_allclose((again - out)[0, ~flex], np.minimum(0.088, jumped - out)[0, ~flex])
    np.testing.assert_allclose(again[0, flex], out[0, flex])


def test_reforce_commands_move_at_most_the_trackers_bound_per_step_inside_the_envelope(tiny_run, hand_spec, tmp_path):
    torch.set_num_threads(1)
    payload = load_checkpoint(tiny_run.final_checkpoint)
    payload["runtime_settings"] = {"reference_envelope": {**CONFIG.to_dict(), "non_flexion_leak": 1.0}}
    controller = ReForceController.from_checkpoint(save_checkpoint(tmp_path / "pinned.pt", payload), hand_spec)
    bound = controller.tracker.max_joint_update_rad
    rng = np.random.default_rng(1)
    q0 = hand_spec.clip(np.zeros(hand_spec.n_joints))
    # A reference that jumps across the joint range every step, as a jittery retargeting would.
    references = [hand_spec.lower + rng.uniform(0, 1, hand_spec.n_joints) * (hand_spec.upper - hand_spec.lower)
                  for _ in range(15)]
    force = np.full(hand_spec.n_fingers, 0.5)
    controller.reset(q0)
    previous = q0
    for q_ref in references:
        command = controller.step(Observation(previous, force, 0.0), Reference(q_ref, force))
        assert np.abs(command - previous).max() <= bound + 1e-9
        previous = command
    controller.reset_batch(q0[None].repeat(2, 0))
    previous = q0[None].repeat(2, 0)
    for q_ref in references:
        command = controller.step_batch(ObservationBatch(previous, force[None].repeat(2, 0), np.zeros(2)),
                                        ReferenceBatch(q_ref[None].repeat(2, 0), force[None].repeat(2, 0)))
        assert np.abs(command - previous).max() <= bound + 1e-9
        previous = command


def test_a_finger_that_touches_where_no_force_is_wanted_yields_to_its_observed_joints(hand_spec):
    yielding = _rule_config(regrip_after_steps=2, yield_reference_below_n=0.1, yield_lead_rad=0.01,
                            yield_before_grip=1.0)
    envelope = ReferenceEnvelope(yielding, hand_spec)
    envelope.reset(4)
    flex = hand_spec.flexion_mask.astype(bool)
    q_ref = hand_spec.clip(np.full((4, hand_spec.n_joints), 0.5))
    q_observed = q_ref - 0.05                     # the servo lags the command by 0.05 rad
    force_ref = np.array([0.0, 0.5, 0.0, 0.0])[:, None].repeat(hand_spec.n_fingers, axis=1)
    force = np.array([1.0, 1.0, 0.2, 1.0])[:, None].repeat(hand_spec.n_fingers, axis=1)
    # Row 0: 1 N where none is wanted: the command goes back to 0.01 rad past the observed joints.
    # Row 1: the same force where 0.5 N is wanted: an excess, which may open but is not forced to.
    # Row 2: 0.2 N where none is wanted, inside the excess margin: not a contact to yield.
    # Row 3: as row 0, but without the observed joints (no yield possible): as with the rule off.
    out = envelope.apply(q_ref[:3], q_ref[:3], force[:3], force_ref[:3], rows=np.arange(3), q_observed=q_observed[:3])
    _assert_flexion_residuals(out, q_ref[:3], flex, [-0.04, 0.0, 0.0])
    np.testing.assert_allclose(out[0, ~flex], q_ref[0, ~flex])          # only the flexion joints yield
    alone = envelope.apply(q_ref[3:], q_ref[3:], force[3:], force_ref[3:], rows=np.array([3]))
    _assert_flexion_residuals(alone, q_ref[3:], flex, [0.0])
    # Step 2: row 0 has touched for 2 steps, it has gripped, and yield_before_grip leaves it alone now:
    # the servo lags by 0.1 rad, which would yield to -0.09; the excess rule keeps it where it was.
    out = envelope.apply(q_ref[:1], q_ref[:1], force[:1], force_ref[:1], rows=np.array([0]),
                         q_observed=q_ref[:1] - 0.1)
    _assert_flexion_residuals(out, q_ref[:1], flex, [-0.04])
    # Without the grip gate it goes on yielding.
    always = ReferenceEnvelope(ReferenceEnvelopeConfig(**{**yielding.to_dict(), "yield_before_grip": 0.0}), hand_spec)
    always.reset(1)
    for lag in (0.05, 0.1):
        out = always.apply(q_ref[:1], q_ref[:1], force[:1], force_ref[:1], q_observed=q_ref[:1] - lag)
    _assert_flexion_residuals(out, q_ref[:1], flex, [-0.09])
    # With yield_above_n 1.5 N the same 1 N contact is not one to yield: as with the rule off.
    light = ReferenceEnvelope(ReferenceEnvelopeConfig(**{**yielding.to_dict(), "yield_above_n": 1.5}), hand_spec)
    light.reset(1)
    out = light.apply(q_ref[:1], q_ref[:1], force[:1], force_ref[:1], q_observed=q_observed[:1])
    _assert_flexion_residuals(out, q_ref[:1], flex, [0.0])
    with pytest.raises(ValueError, match="yield_before_grip"):
        ReferenceEnvelopeConfig(yield_before_grip=2.0)


def test_a_finger_asked_for_force_that_never_touches_reaches_at_the_lead_rate(hand_spec):
    """Hand-computed, reach after 2 steps, lead rate 0.004: rows 0 and 1 are asked for 0.5 N and read 0 N while the
    policy holds its command on q*. On the first step both stay on q* (asked 1 step); on the second (asked 2) their
    residual rises by the lead rate to 0.004. Row 0 goes on: 0.008, 0.012. Row 1 touches (0.3 N) from the third step:
    its count restarts and it stays at 0.004 (in a deficit it may not open). Row 2 is asked for nothing and never
    reaches. Off (0), every row stays on q*."""
    config = _rule_config(regrip_after_steps=5, reach_after_steps=2)
    flex = hand_spec.flexion_mask.astype(bool)
    q_ref = hand_spec.clip(np.full((3, hand_spec.n_joints), 0.5))
    force_ref = np.array([0.5, 0.5, 0.0])[:, None].repeat(hand_spec.n_fingers, axis=1)
    untouched = np.zeros((3, hand_spec.n_fingers))
    touched = untouched.copy()
    touched[1] = 0.3
    envelope = ReferenceEnvelope(config, hand_spec)
    envelope.reset(3)
    off = ReferenceEnvelope(ReferenceEnvelopeConfig(**{**config.to_dict(), "reach_after_steps": 0.0}), hand_spec)
    off.reset(3)
    expected = [[0.0, 0.0, 0.0], [0.004, 0.004, 0.0], [0.008, 0.004, 0.0], [0.012, 0.004, 0.0]]
    for force, residuals in zip((untouched, untouched, touched, touched), expected):
        out = envelope.apply(q_ref, q_ref, force, force_ref)
        _assert_flexion_residuals(out, q_ref, flex, residuals)
        np.testing.assert_allclose(off.apply(q_ref, q_ref, force, force_ref)[:, flex], q_ref[:, flex])
    assert envelope.get_state()["asked_steps"][0, 0] == 4 and envelope.get_state()["asked_steps"][1, 0] == 0


def test_the_reach_waits_for_q_star_to_stop_closing_and_goes_at_most_its_limit_past_it(hand_spec):
    """Hand-computed, reach after 2 steps, lead rate 0.004, settled below 0.002 rad per step, at most 0.006 rad past
    q*; every row is asked for 0.5 N, reads 0 N, and the policy holds its command on q*. Row 0's q* stands still:
    residual 0, 0.004, then capped at 0.006. Row 1's q* closes 0.003 rad per step on steps 2-3 (a reference still
    on its way, like a slowed approach): its count restarts on those steps, so it reaches only from step 5, two
    steps after q* stopped. Row 2's q* opens 0.003 rad per step, which does not stop the count."""
    config = _rule_config(regrip_after_steps=5, reach_after_steps=2, reach_settled_rad=0.002,
                          reach_max_rad=0.006)
    flex = hand_spec.flexion_mask.astype(bool)
    start = hand_spec.clip(np.full((3, hand_spec.n_joints), 0.5))
    closing_per_step = np.array([[0, 0, 0, 0, 0], [0, 0.003, 0.003, 0, 0], [0, -0.003, -0.003, -0.003, -0.003]])
    force_ref = np.full((3, hand_spec.n_fingers), 0.5)
    untouched = np.zeros((3, hand_spec.n_fingers))
    envelope = ReferenceEnvelope(config, hand_spec)
    envelope.reset(3)
    expected = [[0.0, 0.0, 0.0], [0.004, 0.0, 0.004], [0.006, 0.0, 0.006], [0.006, 0.0, 0.006], [0.006, 0.004, 0.006]]
    q_ref = start.copy()
    for step, residuals in enumerate(expected):
        q_ref = q_ref + np.where(flex, closing_per_step[:, step:step + 1], 0.0)
        assert np.all(hand_spec.clip(q_ref) == q_ref)
        out = envelope.apply(q_ref, q_ref, untouched, force_ref)
        _assert_flexion_residuals(out, q_ref, flex, residuals)


def test_the_approach_stays_near_q_star_until_the_grip_or_the_wait_is_over(hand_spec):
    """Hand-computed, lead rate 0.004, at most 0.006 rad past q* before the grip (3 steps in contact) and for at
    most 3 steps of F* without a touch; every row is asked for 0.5 N, q* stands still and the policy commands
    0.01 rad past it (row 2: 0.03). Row 0 never touches: 0.004, capped at 0.006, then its wait is over on step 3
    and it leads to 0.010. Row 1 touches (0.3 N, still a deficit) from step 2 on: its wait restarts, so it stays
    at 0.006 until it has gripped (step 4), then leads to 0.010. Row 2 starts 0.02 past q*, above the cap: it is
    not pulled back, it may not grow while it waits (0.02, 0.02), then leads (0.024, 0.028). Off, every row leads
    at the lead rate from the first step."""
    config = _rule_config(regrip_after_steps=3, approach_max_rad=0.006, approach_for_steps=3)
    flex = hand_spec.flexion_mask.astype(bool)
    q_ref = hand_spec.clip(np.full((3, hand_spec.n_joints), 0.5))
    force_ref = np.full((3, hand_spec.n_fingers), 0.5)
    envelope = ReferenceEnvelope(config, hand_spec)
    envelope.reset(3)
    off = ReferenceEnvelope(ReferenceEnvelopeConfig(**{**config.to_dict(), "approach_max_rad": 0.0}), hand_spec)
    off.reset(3)
    start = np.zeros((3, hand_spec.n_joints))
    start[2] = np.where(flex, 0.02, 0.0)
    for e in (envelope, off):
        e.set_state({**e.get_state(), "residual": start})
    command = q_ref + np.where(flex, 0.01, 0.0)
    command[2] = q_ref[2] + np.where(flex, 0.03, 0.0)
    forces = [np.zeros((3, hand_spec.n_fingers)) for _ in range(5)]
    for step in (1, 2, 3, 4):
        forces[step][1] = 0.3
    expected = [[0.004, 0.004, 0.02], [0.006, 0.006, 0.02], [0.010, 0.006, 0.024], [0.010, 0.010, 0.028],
                [0.010, 0.010, 0.03]]
    expected_off = [[0.004, 0.004, 0.024], [0.008, 0.008, 0.028], [0.010, 0.010, 0.03], [0.010, 0.010, 0.03],
                    [0.010, 0.010, 0.03]]
    for force, residuals, residuals_off in zip(forces, expected, expected_off):
        _assert_flexion_residuals(envelope.apply(command, q_ref, force, force_ref), q_ref, flex, residuals)
        _assert_flexion_residuals(off.apply(command, q_ref, force, force_ref), q_ref, flex, residuals_off)
    assert envelope.get_state()["waiting_steps"][0, 0] == 5 and envelope.get_state()["waiting_steps"][1, 0] == 0


def test_the_approach_waits_only_while_f_star_is_above_its_level(hand_spec):
    """Hand-computed, lead rate 0.004, at most 0.006 rad past q* for 2 steps of waiting; one row, run once per level,
    is asked for 0.05 N (a light reference, under free space's 0.1 N, so the free-space leak is off here), reads 0 N,
    and the policy commands 0.01 rad past q*. Waiting above 0.1 N, the wait never starts: capped at 0.006 on every
    step. Waiting above 0.02 N, the wait ends on step 2 and it leads on: 0.004, 0.008, 0.010."""
    base = dict(lead_rate_rad=0.004, lag_rate_rad=0.004, excess_margin_n=0.3, deficit_margin_n=0.01,
                free_space_n=0.1, free_space_leak=0.0, regrip_after_steps=3, approach_max_rad=0.006,
                approach_for_steps=2)
    flex = hand_spec.flexion_mask.astype(bool)
    q_ref = hand_spec.clip(np.full((1, hand_spec.n_joints), 0.5))
    command = q_ref + np.where(flex, 0.01, 0.0)
    force_ref = np.full((1, hand_spec.n_fingers), 0.05)
    untouched = np.zeros((1, hand_spec.n_fingers))
    for level, expected in ((0.1, [0.004, 0.006, 0.006]), (0.02, [0.004, 0.008, 0.010])):
        envelope = ReferenceEnvelope(ReferenceEnvelopeConfig(**base, approach_wait_above_n=level), hand_spec)
        envelope.reset(1)
        for residual in expected:
            _assert_flexion_residuals(envelope.apply(command, q_ref, untouched, force_ref), q_ref, flex, [residual])


def test_a_finger_still_pressing_after_its_reference_let_go_yields_to_its_observed_joints(hand_spec):
    releasing = _rule_config(release_after_steps=3, release_lead_rad=0.01)
    envelope = ReferenceEnvelope(releasing, hand_spec)
    envelope.reset(3)
    flex = hand_spec.flexion_mask.astype(bool)
    q_ref = hand_spec.clip(np.full((3, hand_spec.n_joints), 0.5))
    q_observed = q_ref - 0.05                     # the servo lags the command by 0.05 rad
    # Row 0: F* asks 0.5 N on the first step, then 0 N; the finger keeps touching at 0.2 N (inside the excess
    #        margin, so no other rule opens it). Three steps after F* fell it yields: 0.01 rad past its joints,
    #        a residual of -0.04 rad.
    # Row 1: the same touch, but F* never asked (a shifted object resting on a finger in the hold): untouched.
    # Row 2: F* asked and fell, but the finger no longer touches (0.05 N): untouched.
    asks = np.array([0.5, 0.0, 0.5])
    force = np.array([0.2, 0.2, 0.05])[:, None].repeat(hand_spec.n_fingers, axis=1)
    expected_row0 = [0.0, 0.0, 0.0, -0.04]        # steps 1-4: F* under 0.1 N for 0, 1, 2, 3 steps
    for step, row0 in enumerate(expected_row0):
        force_ref = (asks if step == 0 else np.zeros(3))[:, None].repeat(hand_spec.n_fingers, axis=1)
        out = envelope.apply(q_ref, q_ref, force, force_ref, q_observed=q_observed)
        _assert_flexion_residuals(out, q_ref, flex, [row0, 0.0, 0.0])
    np.testing.assert_allclose(out[0, ~flex], q_ref[0, ~flex])          # only the flexion joints yield
    assert envelope.get_state()["asked_once"][:, 0].tolist() == [True, False, True]
    # Without the observed joints there is nothing to yield to: as with the rule off.
    blind = ReferenceEnvelope(releasing, hand_spec)
    blind.reset(1)
    for step in range(4):
        force_ref = np.full((1, hand_spec.n_fingers), 0.5 if step == 0 else 0.0)
        out = blind.apply(q_ref[:1], q_ref[:1], force[:1], force_ref)
    _assert_flexion_residuals(out, q_ref[:1], flex, [0.0])
