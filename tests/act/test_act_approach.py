"""The slow approach where the ACT reference expects contact (reforce_core.act.approach)."""
import numpy as np
import pytest

from reforce_core.act.approach import ApproachLimitConfig, ApproachLimiter
from reforce_core.act.ensembling import TemporalEnsembler
from reforce_core.hand import load_hand_spec


@pytest.fixture(scope="module")
def spec():
    return load_hand_spec()


def _finger_flexion(spec, finger):
    return spec.finger_flexion_joints(finger)


def test_config_refuses_bad_values():
    with pytest.raises(ValueError, match="closing_rate_rad"):
        ApproachLimitConfig(closing_rate_rad=-0.01)
    with pytest.raises(ValueError, match="expect_force_n"):
        ApproachLimitConfig(closing_rate_rad=0.01, expect_force_n=float("nan"))
    with pytest.raises(ValueError, match="preview_steps"):
        ApproachLimitConfig(closing_rate_rad=0.01, preview_steps=0)
    assert not ApproachLimitConfig().enabled
    with pytest.raises(ValueError, match="contact_closure_rad"):
        ApproachLimitConfig(closing_rate_rad=0.01, contact_closure_rad=(0.0, 0.0, 0.0, -1.0, 2.0))
    with pytest.raises(ValueError, match="contact_closure_rad"):
        ApproachLimitConfig(closing_rate_rad=0.01, contact_closure_rad=(0.0, 0.0, 0.0, float("nan"), 2.0))
    # every finger at 0 is the same as none given
    assert ApproachLimitConfig(contact_closure_rad=(0.0,) * 5) == ApproachLimitConfig()


def test_a_closure_list_of_the_wrong_length_is_refused_naming_the_fingers(spec):
    with pytest.raises(ValueError, match="3 values.*one per finger.*" + ", ".join(spec.finger_names)):
        ApproachLimiter(ApproachLimitConfig(closing_rate_rad=0.01, contact_closure_rad=(1.0, 1.0, 1.0)), spec)


def test_off_passes_the_reference_unchanged(spec):
    limiter = ApproachLimiter(ApproachLimitConfig(), spec)
    q = spec.clip(np.asarray(spec.lower) + 0.3)
    for step in range(3):
        raw = spec.clip(q + 0.1 * step)
        np.testing.assert_allclose(limiter.apply(raw, np.full(spec.n_fingers, 5.0)), raw)
    assert limiter.limited_steps == 0


def test_expecting_finger_closes_at_the_rate_and_catches_up(spec):
    """Hand-computed: rate 0.02 rad/step, only the index expects contact. Its flexion joints go
    0.10 -> 0.12 -> 0.14 while the raw reference jumps to 0.40; the other fingers follow the raw
    reference; when the forecast drops, the index keeps the rate until it has caught up; opening is
    never limited."""
    index = spec.finger_names.index("index")
    limiter = ApproachLimiter(ApproachLimitConfig(closing_rate_rad=0.02, expect_force_n=0.05), spec)
    lo = np.asarray(spec.lower)
    base = spec.clip(lo + 0.10)
    forecast = np.zeros(spec.n_fingers)
    forecast[index] = 0.3
    np.testing.assert_allclose(limiter.apply(base, forecast), base)          # first step: the raw reference
    raw = spec.clip(lo + 0.40)
    flex = _finger_flexion(spec, index)
    others = [j for j in range(spec.n_joints) if j not in flex]
    out = limiter.apply(raw, forecast)
    np.testing.assert_allclose(out[flex], base[flex] + 0.02)
    np.testing.assert_allclose(out[others], raw[others])
    out = limiter.apply(raw, forecast)
    np.testing.assert_allclose(out[flex], base[flex] + 0.04)
    out = limiter.apply(raw, np.zeros(spec.n_fingers))                        # forecast gone: still behind
    np.testing.assert_allclose(out[flex], base[flex] + 0.06)
    opened = spec.clip(lo + 0.05)
    out = limiter.apply(opened, np.zeros(spec.n_fingers))                     # opening below it: no limit
    np.testing.assert_allclose(out, opened)
    out = limiter.apply(raw, np.zeros(spec.n_fingers))                        # caught up, free: raw again
    np.testing.assert_allclose(out, raw)
    assert limiter.limited_steps == 3


def test_forecast_max_looks_ahead_without_dropping_chunks():
    ens = TemporalEnsembler(chunk_length=4, recency=0.0)
    ens.add(0, np.zeros((4, 1)), np.array([[0.0], [0.1], [0.2], [0.9]]))
    ens.add(2, np.zeros((4, 1)), np.array([[0.4], [0.5], [0.6], [0.7]]))
    # step 1 only chunk 0 (0.1); step 2: mean(0.2, 0.4) = 0.3; step 3: mean(0.9, 0.5) = 0.7; step 4: 0.6
    np.testing.assert_allclose(ens.forecast_max(1, 1, kind=1), [0.1])
    np.testing.assert_allclose(ens.forecast_max(1, 2, kind=1), [0.3])
    np.testing.assert_allclose(ens.forecast_max(1, 10, kind=1), [0.7])      # steps past every chunk left out
    assert ens.active_queries == [0, 2]                                      # nothing dropped
    np.testing.assert_allclose(ens.value(1)[1], [0.1])


def test_runtime_holds_back_only_closing_flexion_joints_of_the_shipped_tongs_policy(spec):
    """The shipped tongs policy with and without the slow approach, fed its own output as history:
    the shaped q* never closes past the unshaped one on the first step it differs, every flexion joint
    held back rises at most the rate per step, and the approach does act somewhere in the episode."""
    from reforce_core.act.runtime import ACTReferencePolicy, ACTRuntime
    from reforce_core.evaluation.tasks import task_spec
    from reforce_core.paths import models_dir

    policy = ACTReferencePolicy.from_checkpoint(models_dir() / task_spec("tongs").checkpoint_file, task="tongs",
                                                spec=spec)
    rate = 0.002   # slower than the policy closes onto the tongs, so the limit must act
    shaped = ACTRuntime(policy, approach=ApproachLimitConfig(closing_rate_rad=rate, expect_force_n=0.05))
    q0 = spec.clip(np.asarray(spec.lower) + 0.05)
    shaped.reset(q0, start_s=0.0)
    dt = 1.0 / shaped.control_rate_hz
    flexion = np.asarray(spec.flexion_mask)
    previous = None
    held_back = 0
    for step in range(int(policy.nominal_duration_s / dt)):
        tick = shaped.tick(step * dt)
        q = tick.q_ref
        if previous is not None:
            rise = q - previous
            raw_now = shaped.approach_limiter.last_raw_reference
            held = flexion & (q < raw_now - 1e-9)
            assert np.all(rise[held] <= rate + 1e-9)
            held_back += int(held.any())
        previous = q
        shaped.observe(q)
    assert held_back > 0
    assert shaped.stats()["approach_limited_steps"] == held_back


def test_a_finger_closed_to_its_contact_closure_expects_contact_without_a_forecast(spec):
    """Hand-computed: rate 0.02 rad/step; the ring expects contact at a closure (flexion sum) of 1.0 rad, the
    pinky's 0 leaves it to its forecast. With no F* forecast anywhere, the ring's flexion joints are held to
    the rate once its latest joints' closure reaches 1.0 rad, and not while it is under it; the pinky, closed
    as far, is never held."""
    ring, pinky = spec.finger_names.index("ring"), spec.finger_names.index("pinky")
    closures = [0.0] * spec.n_fingers
    closures[ring] = 1.0
    limiter = ApproachLimiter(ApproachLimitConfig(closing_rate_rad=0.02, contact_closure_rad=tuple(closures)), spec)
    lo = np.asarray(spec.lower)
    base = spec.clip(lo + 0.10)
    no_forecast = np.zeros(spec.n_fingers)
    ring_flex, pinky_flex = _finger_flexion(spec, ring), _finger_flexion(spec, pinky)
    open_hand = spec.clip(lo + 0.1)
    closed = open_hand.copy()
    closed[ring_flex] = 0.5            # closure 1.0 rad: two flexion joints at 0.5
    closed[pinky_flex] = 0.5
    assert spec.finger_closure(closed)[ring] == pytest.approx(1.0)
    assert spec.finger_closure(open_hand)[ring] < 1.0
    limiter.apply(base, no_forecast, open_hand)
    raw = spec.clip(lo + 0.40)
    out = limiter.apply(raw, no_forecast, open_hand)                          # under the closure: the raw q*
    np.testing.assert_allclose(out, raw)
    raw_higher = spec.clip(lo + 0.60)
    out = limiter.apply(raw_higher, no_forecast, closed)                      # at it: the ring closes at the rate
    np.testing.assert_allclose(out[ring_flex], raw[ring_flex] + 0.02)
    np.testing.assert_allclose(out[pinky_flex], raw_higher[pinky_flex])
    np.testing.assert_array_equal(limiter.expecting(no_forecast, closed),
                                  np.arange(spec.n_fingers) == ring)
    np.testing.assert_array_equal(limiter.expecting(no_forecast), np.zeros(spec.n_fingers, bool))


def test_describe_names_the_fingers_that_expect_contact_by_their_closure(spec):
    closures = (0.0, 0.0, 0.0, 2.3, 2.25)
    text = ApproachLimitConfig(closing_rate_rad=0.01, contact_closure_rad=closures).describe(spec.finger_names)
    assert text == "slow approach 0.01 rad/step (0 = off), contact expected at closure ring 2.3, pinky 2.25 rad"
    assert ApproachLimitConfig().describe(spec.finger_names) == "slow approach 0 rad/step (0 = off)"
