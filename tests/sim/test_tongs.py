"""The articulated tongs: a spring hinge the hand must squeeze shut to pinch the item."""
import numpy as np
import pytest

from reforce_core.data.generator import GeneratorConfig
from reforce_core.sim.hand_sim import HandSim
from reforce_core.sim.objects import (
    OBJECT_FAMILIES,
    TONGS_SPRING_PRELOAD_RAD,
    TONGS_SPRING_STIFFNESS_NM_PER_RAD,
    check_family,
    sample_object,
)
from reforce_core.sim.scene import TONGS_HINGE, TONGS_ITEM_BODY, ScenePlacement


def _tongs_sim(hand_spec):
    obj = sample_object("tongs", np.random.default_rng(0))
    placement = ScenePlacement((0.0, 0.0, 0.3), (0.009 + obj.radius_toward_palm + 0.004, -0.005, 0.07))
    sim = HandSim(hand_spec, obj, placement)
    sim.reset()
    return sim, obj


def test_tongs_is_a_valid_family_but_not_in_the_default_mix():
    assert check_family("tongs") == "tongs"
    assert "tongs" not in OBJECT_FAMILIES
    assert "tongs" not in GeneratorConfig().object_families
    assert GeneratorConfig(object_families=("tongs",)).object_families == ("tongs",)
    with pytest.raises(ValueError, match="tongs"):
        check_family("spoon")
    obj = sample_object("tongs", np.random.default_rng(1))
    assert obj.articulated and not obj.compliant and obj.force_threshold_n == 3.0


def test_the_spring_holds_the_tongs_open_and_a_squeeze_closes_them(hand_spec):
    sim, obj = _tongs_sim(hand_spec)
    hinge = sim.model.joint(TONGS_HINGE)
    assert sim.model.jnt_stiffness[hinge.id] == pytest.approx(TONGS_SPRING_STIFFNESS_NM_PER_RAD)
    for _ in range(20):
        sim.step(sim.q_cmd())
    angle = sim.data.qpos[hinge.qposadr[0]]
    assert abs(angle) < 0.02                       # open, at its stop, under the spring's preload
    # Push the outer arm toward the palm with a force below the preload's: it stays open; above: it closes.
    arm = sim.model.body("tongs_arm").id
    lever = 2 * obj.size[1]                        # the force acts at the arm's tips (world −y is toward the palm)
    preload_force = TONGS_SPRING_STIFFNESS_NM_PER_RAD * TONGS_SPRING_PRELOAD_RAD / lever
    tip = sim.data.xpos[arm] + np.array([-lever, 0.0, 0.0])
    for scale, closes in ((0.5, False), (3.0, True)):
        sim.reset()
        for _ in range(30):
            sim.data.xfrc_applied[:] = 0.0
            force = np.array([0.0, -scale * preload_force, 0.0])
            torque = np.cross(tip - sim.data.xipos[arm], force)
            sim.data.xfrc_applied[arm, :3] = force
            sim.data.xfrc_applied[arm, 3:] = torque
            sim.step(sim.q_cmd())
        assert (sim.data.qpos[hinge.qposadr[0]] > 0.05) == closes


def test_the_item_falls_when_the_hand_does_not_pinch_it(hand_spec):
    sim, _ = _tongs_sim(hand_spec)
    item = sim.model.body(TONGS_ITEM_BODY).id
    start = sim.data.xpos[item].copy()
    for _ in range(10):
        sim.step(sim.q_cmd())
    assert np.linalg.norm(sim.data.xpos[item] - start) < 0.002   # its support holds it
    sim.set_object_supported(False)                                # releases the tongs and the item
    for _ in range(30):
        sim.step(sim.q_cmd())
    assert start[2] - sim.data.xpos[item][2] > 0.02
