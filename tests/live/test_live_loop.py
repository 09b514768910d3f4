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
    flex = hand_spec.finger_flexion_joints(index)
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
    flex = hand_spec.finger_flexion_joints(index)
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


def test_backoff_max_lag_keeps_a_held_finger_within_the_lag_of_its_joints(hand_spec):
    """A finger over its cap whose joints do not follow the back-off (the object holds it): without a limit its
    command sinks further behind them every tick; with cap_backoff_max_lag_rad it stops that far behind, while
    the other fingers and a finger the back-off has not reached yet are unchanged."""
    index = hand_spec.finger_names.index("index")
    flex = hand_spec.finger_flexion_joints(index)
    other = [j for j in range(hand_spec.n_joints) if j not in flex]
    force = np.zeros(hand_spec.n_fingers)
    force[index] = 2.0                                          # over its 1 N cap on every tick
    mid = hand_spec.lower + 0.5 * (hand_spec.upper - hand_spec.lower)
    commands = {}
    for max_lag in (None, 0.03):
        loop = LiveLoop(FollowingController(hand_spec), hand_spec,
                        LiveLoopConfig(force_cap_n=1.0, cap_backoff_rad=0.01, cap_backoff_gain_rad_per_n=0.0,
                                       cap_backoff_max_lag_rad=max_lag))
        _feed(loop, hand_spec, 0.0, q=mid, ref_q=mid)
        loop.tick(0.0)
        commands[max_lag] = []
        for k in range(1, 8):                                   # the joints stay at mid: the finger is held
            _feed(loop, hand_spec, 0.01 * k, q=mid, force=force, ref_q=mid)
            commands[max_lag].append(loop.tick(0.01 * k).q_cmd)
    free, limited = np.array(commands[None]), np.array(commands[0.03])
    np.testing.assert_allclose(free[:, flex], mid[flex] - 0.01 * np.arange(1, 8)[:, None])
    np.testing.assert_allclose(limited[:, flex], np.maximum(mid[flex] - 0.01 * np.arange(1, 8)[:, None],
                                                            mid[flex] - 0.03))
    np.testing.assert_allclose(limited[:3], free[:3])             # within the lag the back-off is unchanged
    np.testing.assert_allclose(limited[:, other], free[:, other])
    assert "at most 0.03 rad behind" in LiveLoopConfig(force_cap_n=1.0, cap_backoff_max_lag_rad=0.03).describe_cap()


@pytest.mark.parametrize("name", ["reforce", "admittance", "replay"])
def test_revise_redoes_the_last_step_as_if_the_newer_reference_had_come_first(hand_spec, name):
    """A reference that arrives after a step: revise() gives exactly the command (and the later
    trajectory) that stepping with that reference in the first place gives."""
    rng = np.random.default_rng(3)
    mid = 0.5 * (hand_spec.lower + hand_spec.upper)
    # Forces above the envelope's free space on every step, and more steps than the shipped envelope's
    # 30 in contact before a finger is holding: the revision must restore that count too.
    steps = [(mid + 0.1 * rng.standard_normal(hand_spec.n_joints), rng.uniform(0.2, 1, hand_spec.n_fingers),
              mid + 0.2 * rng.standard_normal(hand_spec.n_joints), rng.uniform(0, 1, hand_spec.n_fingers))
             for _ in range(45)]
    late = [(mid + 0.2 * rng.standard_normal(hand_spec.n_joints), rng.uniform(0, 1, hand_spec.n_fingers))
            for _ in steps]
    config = LiveLoopConfig(max_step_rad=0.05, force_cap_n=0.8, revisable=True, cap_lookahead_steps=2.0,
                            cap_backoff_gain_rad_per_n=0.05, cap_max_lead_rad=0.05, cap_lead_above_n=0.3,
                            cap_contact_step_rad=0.02, cap_lead_hold_s=0.02)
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


def _index_flexion(hand_spec):
    index = hand_spec.finger_names.index("index")
    return index, hand_spec.finger_flexion_joints(index)


def _tick_index_forces(loop, spec, index, q, forces):
    """One tick per value of ``forces`` (N) on finger ``index`` alone, 10 ms apart, joints and q* held at ``q``."""
    out = []
    for k, value in enumerate(forces):
        force = np.zeros(spec.n_fingers)
        force[index] = value
        _feed(loop, spec, 0.01 * k, q=q, force=force, ref_q=q)
        out.append(loop.tick(0.01 * k))
    return out


def test_look_ahead_stops_a_rising_force_before_the_cap_and_backs_off_by_the_excess(hand_spec):
    # The index force rises 0.2 N per tick (0.1, 0.3, 0.5, 0.7) under a 1 N cap; the controller always closes.
    # Look-ahead 2 ticks: predicted 0.1, 0.7, 0.9, 1.1 N. Hold band from 0.8 N, back-off 0.01 + 0.5 rad/N x excess.
    index, flex = _index_flexion(hand_spec)
    mid = hand_spec.lower + 0.5 * (hand_spec.upper - hand_spec.lower)
    assert np.all(mid[flex] + 0.2 < hand_spec.upper[flex])
    forces = (0.1, 0.3, 0.5, 0.7)

    def run(lookahead):
        loop = LiveLoop(JumpingController(hand_spec), hand_spec,
                        LiveLoopConfig(force_cap_n=1.0, cap_hold_fraction=0.8, cap_lookahead_steps=lookahead,
                                       cap_backoff_rad=0.01, cap_backoff_gain_rad_per_n=0.5, max_step_rad=0.1))
        return _tick_index_forces(loop, hand_spec, index, mid, forces)

    ahead = run(2.0)
    got = [r.q_cmd[flex] - mid[flex] for r in ahead]
    np.testing.assert_allclose(got[0], 0.1)     # predicted 0.1 N: closes by the step bound
    np.testing.assert_allclose(got[1], 0.2)     # 0.3 + 2 x 0.2 = 0.7 N: still closes
    np.testing.assert_allclose(got[2], 0.2)     # 0.5 + 2 x 0.2 = 0.9 N > 0.8 N: holds, 0.5 N under the cap
    np.testing.assert_allclose(got[3], 0.2 - (0.01 + 0.5 * 0.1))   # 1.1 N: backs off 0.06 rad
    assert [r.capped for r in ahead] == [(), (), (), ("index",)]
    other = [j for j in range(hand_spec.n_joints) if hand_spec.joint_finger[j] != index]
    assert np.all(ahead[3].q_cmd[other] >= ahead[2].q_cmd[other])   # the other fingers are free
    # On the measured force alone the same sequence closes on every tick (0.7 N < 0.8 N).
    np.testing.assert_allclose(run(0.0)[3].q_cmd[flex] - mid[flex], 0.4)


def test_look_ahead_from_a_contact_level_ignores_a_touch_and_still_sees_a_ramp(hand_spec):
    # A re-touch from nothing, 0 -> 1.1 N, under a 2.5 N cap with a 2-tick look-ahead predicts 3.3 N and backs the
    # finger off (the tongs' period-2 cycle, session 30). With cap_lookahead_from_n = 0.1 N that first rise is a
    # touch: 1.1 N is under the 1.5 N hold band, so the finger closes on. A rise from
    # 1.1 N to 1.6 N, in contact, is a ramp: 1.6 + 2 x 0.5 = 2.6 N > 2.5 N backs off in both settings.
    index, flex = _index_flexion(hand_spec)
    mid = hand_spec.lower + 0.5 * (hand_spec.upper - hand_spec.lower)
    forces = (0.0, 1.1, 1.6)

    def run(from_n):
        loop = LiveLoop(JumpingController(hand_spec), hand_spec,
                        LiveLoopConfig(force_cap_n=2.5, cap_hold_fraction=0.6, cap_lookahead_steps=2.0,
                                       cap_lookahead_from_n=from_n, cap_backoff_rad=0.01,
                                       cap_backoff_gain_rad_per_n=0.05, max_step_rad=0.1))
        return _tick_index_forces(loop, hand_spec, index, mid, forces), loop

    every, _ = run(None)
    assert [r.capped for r in every] == [(), ("index",), ("index",)]
    np.testing.assert_allclose(every[1].q_cmd[flex] - mid[flex], 0.1 - (0.01 + 0.05 * 0.8))   # 3.3 N: backs off
    touching, loop = run(0.1)
    assert [r.capped for r in touching] == [(), (), ("index",)]
    np.testing.assert_allclose(touching[1].q_cmd[flex] - mid[flex], 0.2)   # 1.1 N < 1.5 N band: closes on
    np.testing.assert_allclose(touching[2].q_cmd[flex] - mid[flex], 0.2 - (0.01 + 0.05 * 0.1))  # 2.6 N: backs off
    assert "rises from above 0.1 N" in loop.config.describe_cap()
    # A reading at the level itself is not above it: no rise counts from there.
    force = np.zeros(hand_spec.n_fingers)
    force[index] = 0.1
    np.testing.assert_allclose(loop.predicted_force(force)[index], 0.1)


def test_lead_and_contact_step_limits_bind_fingers_in_contact_only_inside_the_joint_limits(hand_spec):
    index, flex = _index_flexion(hand_spec)
    middle = hand_spec.finger_names.index("middle")
    ring = hand_spec.finger_names.index("ring")
    mid = hand_spec.lower + 0.5 * (hand_spec.upper - hand_spec.lower)
    force = np.zeros(hand_spec.n_fingers)
    force[index] = 0.2                          # in contact (over the 0.05 N gate)
    force_ref = np.zeros(hand_spec.n_fingers)
    force_ref[middle] = 0.1                     # expected contact: gated too
    config = LiveLoopConfig(force_cap_n=5.0, cap_max_lead_rad=0.03, cap_lead_above_n=0.05,
                            cap_contact_step_rad=0.01)
    loop = LiveLoop(FollowingController(hand_spec), hand_spec, config)
    closing = {index: [], middle: [], ring: []}
    for k in range(5):
        _feed(loop, hand_spec, 0.01 * k, q=mid, force=force, ref_q=hand_spec.upper, ref_f=force_ref)
        q_cmd = loop.tick(0.01 * k).q_cmd
        assert np.all(q_cmd <= hand_spec.upper) and np.all(q_cmd >= hand_spec.lower)
        for finger in closing:
            joint = hand_spec.finger_flexion_joints(finger)[0]
            closing[finger].append(q_cmd[joint] - mid[joint])
    # 0.01 rad per tick until the lead over the (still) observed joints reaches 0.03 rad.
    np.testing.assert_allclose(closing[index], [0.01, 0.02, 0.03, 0.03, 0.03])
    np.testing.assert_allclose(closing[middle], [0.01, 0.02, 0.03, 0.03, 0.03])
    ring_joint = hand_spec.finger_flexion_joints(ring)[0]
    free = [min(0.088 * (k + 1), hand_spec.upper[ring_joint] - mid[ring_joint]) for k in range(5)]
    np.testing.assert_allclose(closing[ring], free)            # a free finger closes at the step bound
    # Near the upper limit the lead limit does not push a command past it.
    near_top = hand_spec.upper - 0.005
    loop = LiveLoop(FollowingController(hand_spec), hand_spec, LiveLoopConfig(force_cap_n=5.0, cap_max_lead_rad=0.03))
    _feed(loop, hand_spec, 0.0, q=near_top, ref_q=hand_spec.upper + 1.0)
    np.testing.assert_allclose(loop.tick(0.0).q_cmd, hand_spec.upper)


def test_lead_gate_holds_after_the_contact_breaks_and_can_take_the_whole_hand(hand_spec):
    index, flex = _index_flexion(hand_spec)
    ring = hand_spec.finger_names.index("ring")
    ring_flex = hand_spec.finger_flexion_joints(ring)
    mid = hand_spec.lower + 0.5 * (hand_spec.upper - hand_spec.lower)

    def lead(whole_hand):
        loop = LiveLoop(FollowingController(hand_spec), hand_spec,
                        LiveLoopConfig(force_cap_n=5.0, cap_max_lead_rad=0.02, cap_lead_above_n=0.05,
                                       cap_lead_hold_s=0.025, cap_lead_whole_hand=whole_hand))
        out = []
        for k in range(5):
            force = np.zeros(hand_spec.n_fingers)
            force[index] = 0.2 if k == 0 else 0.0   # touches at 0 s, then free
            q = mid + 0.05 * k                      # the joints follow, so the step bound never binds
            _feed(loop, hand_spec, 0.01 * k, q=q, force=force, ref_q=hand_spec.upper, ref_f=np.zeros(5))
            q_cmd = loop.tick(0.01 * k).q_cmd
            out.append((q_cmd - q)[flex + ring_flex])
        return np.array(out)

    alone = lead(False)
    assert np.all(alone[:3, :len(flex)] <= 0.02 + 1e-12)    # 0, 0.01, 0.02 s: within 0.025 s of the touch
    assert np.all(alone[3:, :len(flex)] > 0.02)             # 0.03 s on: free again
    assert np.all(alone[:, len(flex):] > 0.02)              # the ring finger never touched
    hand = lead(True)
    assert np.all(hand[:3] <= 0.02 + 1e-12) and np.all(hand[3:] > 0.02)


def test_bad_cap_settings_are_refused():
    for kwargs, name in ((dict(cap_lookahead_steps=-1.0), "cap_lookahead_steps"),
                         (dict(cap_backoff_gain_rad_per_n=-0.1), "cap_backoff_gain_rad_per_n"),
                         (dict(cap_backoff_rad=float("nan")), "cap_backoff_rad"),
                         (dict(cap_max_lead_rad=0.0), "cap_max_lead_rad"),
                         (dict(cap_backoff_max_lag_rad=0.0), "cap_backoff_max_lag_rad"),
                         (dict(cap_backoff_max_lag_rad=float("inf")), "cap_backoff_max_lag_rad"),
                         (dict(cap_max_lead_rad=float("nan")), "cap_max_lead_rad"),
                         (dict(cap_lead_above_n=-0.1), "cap_lead_above_n"),
                         (dict(cap_contact_step_rad=0.0), "cap_contact_step_rad"),
                         (dict(cap_lead_hold_s=-1.0), "cap_lead_hold_s"),
                         (dict(cap_lookahead_from_n=0.0), "cap_lookahead_from_n"),
                         (dict(cap_lookahead_from_n=float("nan")), "cap_lookahead_from_n")):
        with pytest.raises(ValueError, match=name):
            LiveLoopConfig(force_cap_n=1.0, **kwargs)


class AccumulatingController(Controller):
    """Closes every joint by 0.02 rad per step from its own last command, like a tracker's accumulated command."""

    name = "accumulating"

    def reset(self, q_initial):
        self.command = np.asarray(q_initial, dtype=float).copy()

    def step(self, observation, reference):
        self.command = self.command + 0.02
        return self.command.copy()

    def continue_from(self, q_cmd):
        self.command = np.asarray(q_cmd, dtype=float).copy()


@pytest.mark.parametrize("anti_windup", [False, True])
def test_anti_windup_continues_from_the_capped_command_when_the_cap_lets_go(hand_spec, anti_windup):
    # The index finger is over its 1 N cap for three ticks (back-off 0.01 rad per tick from the last command), then
    # free. Hand-computed, on the index flexion joints from mid-range (max_step_rad 0.05):
    #   tick 0 (free): mid + 0.02; ticks 1-3 (over): mid + 0.01, mid, mid - 0.01;
    #   tick 4 (free): the controller's own command is mid + 0.10 (five steps of 0.02), so without anti-windup
    #   the step bound lets it jump to mid - 0.01 + 0.05 = mid + 0.04; with it the controller went on from the
    #   sent mid - 0.01 and asks for mid + 0.01.
    index = hand_spec.finger_names.index("index")
    flex = hand_spec.finger_flexion_joints(index)
    mid = hand_spec.lower + 0.5 * (hand_spec.upper - hand_spec.lower)
    controller = AccumulatingController(hand_spec)
    loop = LiveLoop(controller, hand_spec, LiveLoopConfig(force_cap_n=1.0, cap_backoff_rad=0.01, max_step_rad=0.05,
                                                          cap_anti_windup=anti_windup))
    over = np.zeros(hand_spec.n_fingers)
    over[index] = 2.0
    sent = []
    for tick, force in enumerate([None, over, over, over, None]):
        _feed(loop, hand_spec, 0.01 * tick, q=mid, force=force, ref_q=mid)
        sent.append(loop.tick(0.01 * tick).q_cmd)
    for tick, expected in enumerate([0.02, 0.01, 0.0, -0.01]):
        np.testing.assert_allclose(sent[tick][flex], mid[flex] + expected, atol=1e-12)
    np.testing.assert_allclose(sent[4][flex], mid[flex] + (0.01 if anti_windup else 0.04), atol=1e-12)
    other = [j for j in range(hand_spec.n_joints) if hand_spec.joint_finger[j] != index]
    np.testing.assert_allclose(sent[4][other], np.minimum(mid[other] + 0.10, hand_spec.upper[other]), atol=1e-12)
    if anti_windup:
        np.testing.assert_allclose(controller.command, sent[4])


def test_anti_windup_sets_the_reforce_trackers_accumulated_command(hand_spec):
    # The shipped tracker behind a 0.5 N cap with a finger at 2 N: the command it continues from is the one sent.
    controller = make_controller("reforce", hand_spec)
    loop = LiveLoop(controller, hand_spec, LiveLoopConfig(force_cap_n=0.5, cap_backoff_rad=0.05,
                                                          cap_anti_windup=True))
    mid = hand_spec.lower + 0.5 * (hand_spec.upper - hand_spec.lower)
    force = np.full(hand_spec.n_fingers, 2.0)
    for tick in range(3):
        _feed(loop, hand_spec, 0.01 * tick, q=mid, force=force, ref_q=mid, ref_f=np.full(hand_spec.n_fingers, 1.0))
        sent = loop.tick(0.01 * tick).q_cmd
        np.testing.assert_allclose(controller.tracker.q_cmd, sent)
    flex = hand_spec.flexion_mask
    assert np.all(sent[flex] < mid[flex])      # backed off, and the tracker knows it


class LeadingController(Controller):
    """Commands every joint 0.3 rad past its observed angle: a servo left to wind up against a block."""

    name = "leading"

    def reset(self, q_initial):
        pass

    def step(self, observation, reference):
        return observation.q + 0.3


def test_stall_limit_bounds_the_lead_of_still_fingers_only(hand_spec):
    # Cap 2.5 N, stall limit 0.08 rad for fingers still within 0.005 rad per tick, fingertip under 0.1 N and F*
    # under 0.3 N. Hand-computed on the flexion joints, from mid-range with no step bound in the way:
    #   tick 0: no previous observation, no finger is stalled: mid + 0.3 everywhere;
    #   tick 1: nothing moved: every finger is stalled except the thumb (0.2 N at its fingertip) and the
    #           ring (F* 0.5 N): mid + 0.08 on index, middle and pinky, mid + 0.3 on thumb and ring;
    #   tick 2: the index moved 0.01 rad (not still): mid + 0.31 there; middle and pinky stay limited.
    names = hand_spec.finger_names
    flex = {f: hand_spec.finger_flexion_joints(names.index(f))
            for f in names}
    mid = hand_spec.lower + 0.5 * (hand_spec.upper - hand_spec.lower)
    config = LiveLoopConfig(force_cap_n=2.5, max_step_rad=1.0, cap_stall_lead_rad=0.08, cap_stall_speed_rad=0.005,
                            cap_stall_below_n=0.1, cap_stall_ref_below_n=0.3)
    assert "stall lead limit 0.08 rad" in config.describe_cap()
    loop = LiveLoop(LeadingController(hand_spec), hand_spec, config)
    force = np.zeros(hand_spec.n_fingers)
    force[names.index("thumb")] = 0.2
    force_ref = np.full(hand_spec.n_fingers, 0.05)
    force_ref[names.index("ring")] = 0.5
    observed = [mid, mid, mid.copy()]
    observed[2][flex["index"]] += 0.01
    sent = []
    for tick, q in enumerate(observed):
        _feed(loop, hand_spec, 0.01 * tick, q=q, force=force, ref_q=mid, ref_f=force_ref)
        sent.append(loop.tick(0.01 * tick).q_cmd)
    expected = {0: dict.fromkeys(names, 0.3),
                1: dict(thumb=0.3, index=0.08, middle=0.08, ring=0.3, pinky=0.08),
                2: dict(thumb=0.3, index=0.31, middle=0.08, ring=0.3, pinky=0.08)}
    for tick, per_finger in expected.items():
        for finger, lead in per_finger.items():
            j = flex[finger]
            np.testing.assert_allclose(sent[tick][j], np.minimum(mid[j] + lead, hand_spec.upper[j]), atol=1e-12,
                                       err_msg=f"tick {tick} {finger}")
    non_flexion = ~hand_spec.flexion_mask
    np.testing.assert_allclose(sent[1][non_flexion], np.minimum(mid + 0.3, hand_spec.upper)[non_flexion])


def test_stall_limit_is_off_without_a_cap_and_refuses_bad_settings(hand_spec):
    loop = LiveLoop(LeadingController(hand_spec), hand_spec, LiveLoopConfig(max_step_rad=1.0, cap_stall_lead_rad=0.08))
    mid = hand_spec.lower + 0.5 * (hand_spec.upper - hand_spec.lower)
    for tick in range(2):
        _feed(loop, hand_spec, 0.01 * tick, q=mid, force=np.zeros(hand_spec.n_fingers), ref_q=mid)
        sent = loop.tick(0.01 * tick).q_cmd
    np.testing.assert_allclose(sent, np.minimum(mid + 0.3, hand_spec.upper))
    with pytest.raises(ValueError, match="cap_stall_lead_rad"):
        LiveLoopConfig(force_cap_n=2.5, cap_stall_lead_rad=0.0)
    with pytest.raises(ValueError, match="cap_stall_speed_rad"):
        LiveLoopConfig(force_cap_n=2.5, cap_stall_lead_rad=0.08, cap_stall_speed_rad=float("nan"))
