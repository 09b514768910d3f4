"""DelayedReference: a controller acting on its reference a fixed number of steps late."""
import numpy as np
import pytest

from reforce_core.controllers import Observation, ObservationBatch, Reference, ReferenceBatch, make_controller
from reforce_core.controllers.reference_delay import DelayedReference


def _references(hand_spec, steps):
    """A reference whose q* moves a little each step, so every step's command names the step it came from."""
    base = hand_spec.clip(0.5 * (hand_spec.lower + hand_spec.upper))
    return [Reference(base + 0.01 * t, np.full(hand_spec.n_fingers, 0.1 * t)) for t in range(steps)]


def test_replay_behind_a_delay_executes_the_reference_of_that_many_steps_before(hand_spec):
    delayed = make_controller("replay", hand_spec, reference_delay_steps=3)
    assert isinstance(delayed, DelayedReference) and delayed.name == "replay"
    references = _references(hand_spec, 8)
    delayed.reset(references[0].q)
    observation = Observation(np.zeros(hand_spec.n_joints), np.zeros(hand_spec.n_fingers))
    out = [delayed.step(observation, r) for r in references]
    for t, command in enumerate(out):
        assert np.allclose(command, hand_spec.clip(references[max(t - 3, 0)].q)), t   # the first until 3 have passed
    # no delay: the registry returns the controller itself
    assert not isinstance(make_controller("replay", hand_spec, reference_delay_steps=0), DelayedReference)


def test_the_batched_path_delays_each_row_and_a_reset_starts_over(hand_spec):
    delayed = make_controller("replay", hand_spec, reference_delay_steps=2)
    references = _references(hand_spec, 6)
    rows = 3
    for _ in range(2):                                     # the second episode must not see the first's references
        delayed.reset_batch(np.zeros((rows, hand_spec.n_joints)))
        observations = ObservationBatch(np.zeros((rows, hand_spec.n_joints)), np.zeros((rows, hand_spec.n_fingers)),
                                        np.zeros(rows))
        q = np.zeros((rows, hand_spec.n_joints))
        force = np.zeros((rows, hand_spec.n_fingers))
        for t, r in enumerate(references):
            q[:] = r.q + np.arange(rows)[:, None] * 0.001     # refilled in place, as a rollout does
            force[:] = r.force
            out = delayed.step_batch(observations, ReferenceBatch(q, force))
            expected = references[max(t - 2, 0)].q + np.arange(rows)[:, None] * 0.001
            assert np.allclose(out, hand_spec.clip(expected)), t
        references = references[::-1]


def test_state_round_trip_replays_the_same_commands(hand_spec):
    delayed = make_controller("admittance", hand_spec, reference_delay_steps=4)
    references = _references(hand_spec, 10)
    observation = Observation(references[0].q, np.full(hand_spec.n_fingers, 0.05))
    delayed.reset(references[0].q)
    for r in references[:5]:
        delayed.step(observation, r)
    saved = delayed.get_state()
    first = [delayed.step(observation, r) for r in references[5:]]
    delayed.set_state(saved)
    again = [delayed.step(observation, r) for r in references[5:]]
    assert np.allclose(first, again)


@pytest.mark.parametrize("bad", [-1, 2.5, True, "4"])
def test_a_bad_delay_is_refused_with_its_value(hand_spec, bad):
    with pytest.raises(ValueError, match="whole number of control steps"):
        make_controller("replay", hand_spec, reference_delay_steps=bad)
