"""LiveLoop: hold on stale inputs, resume, force cap, bounded commands."""
import numpy as np
import pytest

from reforce_core.controllers.base import Controller
from reforce_core.controllers.registry import make_controller
from reforce_core.controllers.replay import ReplayController
from reforce_core.live_loop import LiveLoop, LiveLoopConfig


class JumpingController(Controller):
    """Asks for a huge jump every step: the loop must bound it."""

    name = "jumping"

    def reset(self, q_initial):
        self.steps = 0

    def step(self, observation, reference):
        self.steps += 1
        return reference.q + 10.0


def _feed(loop, spec, now, q=None, force=None, ref_q=None, ref_f=None, skip=()):
    values = {"joint_states": q if q is not None else np.zeros(spec.n_joints),
              "fingertip_force": force if force is not None else np.zeros(spec.n_fingers),
              "reference_joints": ref_q if ref_q is not None else np.zeros(spec.n_joints),
              "reference_force": ref_f if ref_f is not None else np.ones(spec.n_fingers)}
    for name, value in values.items():
        if name not in skip:
            loop.update(name, value, now)


def test_waits_for_every_input_before_commanding(hand_spec):
    loop = LiveLoop(JumpingController(hand_spec), hand_spec)
    _feed(loop, hand_spec, 0.0, skip=("reference_force",))
    result = loop.tick(0.01)
    assert result.q_cmd is None and result.holding and "reference_force" in result.reason


def test_commands_are_bounded_and_inside_limits(hand_spec):
    loop = LiveLoop(JumpingController(hand_spec), hand_spec, LiveLoopConfig(max_step_rad=0.05))
    previous = np.zeros(hand_spec.n_joints)
    for k in range(100):
        _feed(loop, hand_spec, k * 0.01)
        q_cmd = loop.tick(k * 0.01).q_cmd
        assert np.all(q_cmd <= hand_spec.upper) and np.all(q_cmd >= hand_spec.lower)
        assert np.max(np.abs(q_cmd - previous)) <= 0.05 + 1e-12
        previous = q_cmd
    np.testing.assert_allclose(previous, hand_spec.upper)


def test_holds_once_on_stale_forces_and_resumes(hand_spec):
    controller = JumpingController(hand_spec)
    loop = LiveLoop(controller, hand_spec, LiveLoopConfig(staleness_timeout_s=0.1))
    _feed(loop, hand_spec, 0.0)
    first = loop.tick(0.0)
    assert first.changed and not first.holding
    # Forces stop; the others keep coming.
    results = []
    for k in range(1, 40):
        _feed(loop, hand_spec, k * 0.01, skip=("fingertip_force",))
        results.append(loop.tick(k * 0.01))
    holding = [r for r in results if r.holding]
    assert holding, "the loop must hold once forces are stale"
    assert sum(r.changed for r in results) == 1, "say so once"
    assert all(np.array_equal(r.q_cmd, holding[0].q_cmd) for r in holding)
    assert "fingertip_force" in holding[0].reason
    steps_while_holding = controller.steps
    _feed(loop, hand_spec, 0.5)
    resumed = loop.tick(0.5)
    assert not resumed.holding and resumed.changed and controller.steps == steps_while_holding + 1


def test_force_cap_backs_the_finger_off(hand_spec):
    class Hold(Controller):
        def reset(self, q_initial):
            pass

        def step(self, observation, reference):
            return reference.q

    q_ref = np.clip(np.full(hand_spec.n_joints, 1.0), hand_spec.lower, hand_spec.upper)
    loop = LiveLoop(Hold(hand_spec), hand_spec, LiveLoopConfig(force_cap_n=2.0, cap_backoff_rad=0.02))
    _feed(loop, hand_spec, 0.0, q=q_ref, ref_q=q_ref)
    start = loop.tick(0.0).q_cmd
    force = np.zeros(hand_spec.n_fingers)
    index = hand_spec.finger_names.index("index")
    force[index] = 3.0
    _feed(loop, hand_spec, 0.01, q=q_ref, ref_q=q_ref, force=force)
    result = loop.tick(0.01)
    assert result.capped == ("index",)
    for finger, joints in enumerate(hand_spec.finger_joint_indices):
        for j in joints:
            expected = start[j] - 0.02 if finger == index and hand_spec.flexion_mask[j] else start[j]
            assert result.q_cmd[j] == pytest.approx(expected)


def test_bad_config_is_refused():
    with pytest.raises(ValueError, match="staleness_timeout_s"):
        LiveLoopConfig(staleness_timeout_s=0)
    with pytest.raises(ValueError, match="force_cap_n"):
        LiveLoopConfig(force_cap_n=-1.0)


def test_cap_hold_band_stops_a_pushing_controller_from_reclosing_under_the_cap(hand_spec):
    # A controller that always asks to close hard; the index finger reads 0.9 N, under its 1 N cap.
    index = hand_spec.finger_names.index("index")
    flex = [j for j in hand_spec.finger_joint_indices[index] if hand_spec.flexion_mask[j]]
    force = np.zeros(hand_spec.n_fingers)
    force[index] = 0.9
    mid = hand_spec.lower + 0.5 * (hand_spec.upper - hand_spec.lower)
    results = {}
    for fraction in (1.0, 0.7):
        loop = LiveLoop(JumpingController(hand_spec), hand_spec,
                        LiveLoopConfig(force_cap_n=1.0, cap_hold_fraction=fraction, max_step_rad=0.05))
        _feed(loop, hand_spec, 0.0, q=mid, force=force, ref_q=mid)
        first = loop.tick(0.0).q_cmd
        _feed(loop, hand_spec, 0.01, q=mid, force=force, ref_q=mid)
        results[fraction] = (first, loop.tick(0.01).q_cmd)
    first, second = results[1.0]
    assert np.all(second[flex] > first[flex])                   # no band: it keeps closing under the cap
    first, second = results[0.7]
    np.testing.assert_array_equal(second[flex], first[flex])   # band: held
    other = [j for j in range(hand_spec.n_joints) if hand_spec.joint_finger[j] != index]
    assert np.all(second[other] >= first[other])                # the other fingers are free
    with pytest.raises(ValueError, match="cap_hold_fraction"):
        LiveLoopConfig(cap_hold_fraction=0.0)


class FollowingController(Controller):
    """Commands the reference as given."""

    name = "following"

    def reset(self, q_initial):
        pass

    def step(self, observation, reference):
        return reference.q.copy()


def test_cap_backoff_from_observed_starts_below_a_lagging_finger(hand_spec):
    index = hand_spec.finger_names.index("index")
    flex = [j for j in hand_spec.finger_joint_indices[index] if hand_spec.flexion_mask[j]]
    force = np.zeros(hand_spec.n_fingers)
    force[index] = 2.0                                          # over its 1 N cap
    mid = hand_spec.lower + 0.5 * (hand_spec.upper - hand_spec.lower)
    lagging = mid.copy()
    lagging[flex] -= 0.04                                       # the joints trail the command by 0.04 rad
    out = {}
    for from_observed in (False, True):
        loop = LiveLoop(FollowingController(hand_spec), hand_spec,
                        LiveLoopConfig(force_cap_n=1.0, cap_backoff_from_observed=from_observed))
        _feed(loop, hand_spec, 0.0, q=mid, ref_q=mid)
        np.testing.assert_allclose(loop.tick(0.0).q_cmd, mid)  # last command = mid
        _feed(loop, hand_spec, 0.01, q=lagging, force=force, ref_q=mid)
        out[from_observed] = loop.tick(0.01).q_cmd
    np.testing.assert_allclose(out[False][flex], mid[flex] - 0.01)
    np.testing.assert_allclose(out[True][flex], lagging[flex] - 0.01)


@pytest.mark.parametrize("name", ["reforce", "admittance", "replay"])
def test_revise_redoes_the_last_step_as_if_the_newer_reference_had_come_first(hand_spec, name):
    """A reference that arrives after a step: revise() gives exactly the command (and the later
    trajectory) that stepping with that reference in the first place gives."""
    rng = np.random.default_rng(3)
    mid = 0.5 * (hand_spec.lower + hand_spec.upper)
    steps = [(mid + 0.1 * rng.standard_normal(hand_spec.n_joints), rng.uniform(0, 1, hand_spec.n_fingers),
              mid + 0.2 * rng.standard_normal(hand_spec.n_joints), rng.uniform(0, 1, hand_spec.n_fingers))
             for _ in range(12)]
    late = [(mid + 0.2 * rng.standard_normal(hand_spec.n_joints), rng.uniform(0, 1, hand_spec.n_fingers))
            for _ in steps]
    config = LiveLoopConfig(max_step_rad=0.05, force_cap_n=0.8, revisable=True)
    revised = LiveLoop(make_controller(name, hand_spec), hand_spec, config)
    direct = LiveLoop(make_controller(name, hand_spec), hand_spec, config)
    for k, ((q, f, rq, rf), (late_q, late_f)) in enumerate(zip(steps, late)):
        now = 0.01 * k
        _feed(revised, hand_spec, now, q, f, rq, rf)
        revised.tick(now)                                  # this period's step, with the older reference
        _feed(revised, hand_spec, now + 0.004, ref_q=late_q, ref_f=late_f, skip=("joint_states", "fingertip_force"))
        got = revised.revise(now + 0.004)                  # ... redone once the newer one came
        _feed(direct, hand_spec, now, q, f, late_q, late_f)
        want = direct.tick(now + 0.004)
        np.testing.assert_allclose(got.q_cmd, want.q_cmd, atol=1e-12)
    if name != "replay":   # a controller with state: the revision did not step it twice
        assert np.abs(revised.last_command - direct.last_command).max() < 1e-12


def test_revise_does_nothing_while_holding_and_needs_a_revisable_loop(hand_spec):
    loop = LiveLoop(JumpingController(hand_spec), hand_spec)
    with pytest.raises(RuntimeError, match="revisable"):
        loop.revise(0.0)
    with pytest.raises(NotImplementedError, match="jumping"):
        LiveLoop(JumpingController(hand_spec), hand_spec, LiveLoopConfig(revisable=True))
    loop = LiveLoop(ReplayController(hand_spec), hand_spec, LiveLoopConfig(revisable=True, staleness_timeout_s=0.1))
    assert loop.revise(0.0) is None                        # nothing stepped yet
    _feed(loop, hand_spec, 0.0)
    assert not loop.tick(0.0).holding and loop.revise(0.01) is not None
    assert loop.tick(0.5).holding and loop.revise(0.5) is None   # stale: holding, no revision
