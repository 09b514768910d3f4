"""HandSim behaviour: commands are clipped, support release, sensor model, config validation."""
from xml.etree import ElementTree as ET

import mujoco
import numpy as np
import pytest

from reforce_core.sim import HandSim, SimConfig
from reforce_core.sim.hand_sim import SimulationUnstable, pad_angle_deg
from reforce_core.sim.objects import ObjectParams, sample_object
from reforce_core.sim.scene import ScenePlacement, contact_attributes
from reforce_core.sim.sensors import ForceSensor, ForceSensorConfig

CUP = ObjectParams("paper_cup", (0.035, 0.05), 0.012, 0.8, 0.04, 1.0)


def _sim(hand_spec, obj=CUP, **config):
    placement = ScenePlacement((0.0, 0.0, 0.3), (0.009 + obj.radius_toward_palm + 0.004, -0.005, 0.07))
    return HandSim(hand_spec, obj, placement, SimConfig(**config))


def test_physics_step_must_divide_control_period():
    with pytest.raises(ValueError, match="physics_rate_hz"):
        SimConfig(control_rate_hz=100.0, physics_rate_hz=450.0)


def test_object_validation_names_the_field():
    with pytest.raises(ValueError, match="unknown object family 'teapot'"):
        ObjectParams("teapot", (0.1,), 0.1, 1.0, 0.01, 1.0)
    with pytest.raises(ValueError, match="size"):
        ObjectParams("sphere", (-0.01,), 0.1, 1.0, 0.01, 1.0)


def test_commands_are_clipped_to_joint_limits(hand_spec):
    sim = _sim(hand_spec)
    sim.step(hand_spec.upper + 1.0)
    np.testing.assert_allclose(sim.q_cmd(), hand_spec.upper)
    with pytest.raises(ValueError):
        sim.step(np.full(hand_spec.n_joints, np.nan))


def test_free_fingers_read_zero_force(hand_spec):
    sim = _sim(hand_spec)
    for _ in range(20):
        sim.step(np.zeros(hand_spec.n_joints))
    assert np.all(sim.force_true() == 0.0)


def _press_until(hand_spec, obj, target_force_n=1.0):
    """Press the index fingertip into a wall made of ``obj``'s contact material until ~target_force_n."""
    root = ET.parse(hand_spec.mjcf_path).getroot()
    root.find("option").set("gravity", "0 0 0")
    ET.SubElement(root.find("worldbody"), "geom", name="wall", type="box", pos="0.03 0.0265 0.19",
                  size="0.01 0.02 0.03", contype="1", conaffinity="1", condim="3", **contact_attributes(obj))
    model = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    data = mujoco.MjData(model)
    actuator = model.actuator("right_hand_index_joint2").id
    sensor = model.sensor("index_touch").adr[0]
    force, depth = 0.0, 0.0
    while force < target_force_n and data.ctrl[actuator] < 1.5:
        data.ctrl[actuator] += 0.002
        mujoco.mj_step(model, data, nstep=10)
        force = float(data.sensordata[sensor])
        depth = max([-c.dist for c in data.contact[:data.ncon]], default=0.0)
    return force, depth


def test_compliant_cup_yields_visibly_under_one_newton(hand_spec):
    """Pressed with about 1 N, the paper cup yields by millimetres; a rigid box by far less."""
    cup_force, cup_depth = _press_until(hand_spec, CUP)
    box_force, box_depth = _press_until(hand_spec, ObjectParams("box", (0.03, 0.03, 0.05), 0.1, 0.8, 0.005, 1.0))
    assert 1.0 <= cup_force < 1.5 and 1.0 <= box_force < 1.5
    assert cup_depth > 0.002
    assert box_depth < 0.25 * cup_depth


def test_force_sensor_latency_and_bias():
    rng = np.random.default_rng(0)
    sensor = ForceSensor(ForceSensorConfig(noise_std_n=0.0, bias_std_n=0.0, latency_steps=2), 5, rng)
    readings = [sensor.measure(np.full(5, float(k))) for k in range(5)]
    assert [r[0] for r in readings] == [0.0, 0.0, 0.0, 1.0, 2.0]
    biased = ForceSensor(ForceSensorConfig(noise_std_n=0.0, bias_std_n=0.5, latency_steps=0), 5, rng)
    offset = biased.measure(np.zeros(5))
    assert np.all(offset != 0) and np.allclose(biased.measure(np.zeros(5)), offset)


def test_every_family_can_be_built(hand_spec):
    rng = np.random.default_rng(3)
    for family in ("cylinder", "box", "sphere", "capsule", "paper_cup"):
        sim = _sim(hand_spec, obj=sample_object(family, rng))
        sim.step(np.zeros(hand_spec.n_joints))
        assert np.all(np.isfinite(sim.object_pose()))


def _close_on_cup(sim, hand_spec, steps=80):
    """Close every flexion joint toward 80 % of its range (onto the cup); the readings of each step."""
    target = hand_spec.clip(np.zeros(hand_spec.n_joints))
    target[hand_spec.flexion_mask] = 0.8 * hand_spec.upper[hand_spec.flexion_mask]
    rows = []
    for t in range(steps):
        row = [np.zeros(hand_spec.n_joints), np.zeros(hand_spec.n_fingers), np.zeros(hand_spec.n_fingers),
               np.zeros(7), np.zeros(7)]
        sim.read_into(*row)
        rows.append(row)
        sim.step(target * min(1.0, t / 30))
    return rows


def test_read_into_gives_the_readers_values(hand_spec):
    sim = _sim(hand_spec)
    rows = _close_on_cup(sim, hand_spec)
    q_obs, force, force_true, palm_pose, object_pose = rows[-1]
    sim.read_into(q_obs, force, force_true, palm_pose, object_pose)
    assert np.array_equal(q_obs, sim.q_obs()) and np.array_equal(force, sim.force())
    assert np.array_equal(force_true, sim.force_true()) and force_true.max() > 0.05   # the cup is held
    assert np.array_equal(palm_pose, sim.palm_pose()) and np.array_equal(object_pose, sim.object_pose())


def test_a_shared_compiled_model_gives_the_same_rollout(hand_spec):
    from reforce_core.sim.hand_sim import compile_scene

    own = _sim(hand_spec)
    model = compile_scene(hand_spec, own.obj, own.placement, own.config)
    first = HandSim(hand_spec, own.obj, own.placement, own.config, model=model)
    second = HandSim(hand_spec, own.obj, own.placement, own.config, model=model)
    expected = _close_on_cup(own, hand_spec)
    for sim in (first, second):      # one after the other on the same model, as evaluation does
        for got, want in zip(_close_on_cup(sim, hand_spec), expected):
            assert all(np.array_equal(g, w) for g, w in zip(got, want))
    with pytest.raises(ValueError, match="compile_scene"):
        HandSim(hand_spec, own.obj, own.placement, SimConfig(physics_rate_hz=1000.0), model=model)


@pytest.mark.parametrize("field", ["qvel", "qpos"])
def test_a_state_mujoco_resets_itself_is_reported_as_divergence(hand_spec, field):
    """MuJoCo silently restores the initial state on a NaN qpos/qvel; the sim must not carry on as if
    nothing happened (the restarted scene is finite, so only its warning counters tell)."""
    sim = _sim(hand_spec)
    sim.step(np.zeros(hand_spec.n_joints))
    getattr(sim.data, field)[0] = np.nan
    with pytest.raises(SimulationUnstable, match="diverged"):
        sim.step(np.zeros(hand_spec.n_joints))


def test_support_release_softens_the_welds_then_switches_them_off(hand_spec):
    from reforce_core.sim.episode_script import SUPPORT_RELEASE_SOFTNESS, SupportRelease

    sim = _sim(hand_spec)
    base = sim.model.eq_solref[sim._support_ids, 0].copy()
    release = SupportRelease(sim, steps=3)
    assert release.step(due=False) is None  # not due yet: nothing changes
    np.testing.assert_allclose(sim.model.eq_solref[sim._support_ids, 0], base)
    seen, events = [], []
    for _ in range(3):
        events.append(release.step(due=True))
        seen.append(sim.model.eq_solref[sim._support_ids, 0] / base)
        assert sim.object_supported
    assert events == ["softening", None, None]
    np.testing.assert_allclose(np.array(seen)[:, 0], SUPPORT_RELEASE_SOFTNESS ** (np.arange(1, 4) / 3))
    assert release.step(due=True) == "released"   # then off, with the scene's time constant back
    assert not sim.object_supported and release.finished
    np.testing.assert_allclose(sim.model.eq_solref[sim._support_ids, 0], base)
    assert release.step(due=True) is None          # once
    at_once = SupportRelease(_sim(hand_spec), steps=0)
    assert at_once.step(due=True) == "released"
    assert not at_once.sim.object_supported
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="support release steps"):
            SupportRelease(sim, steps=bad)
    sim.set_support_softness(10.0)
    sim.reset()                            # a reset restores the scene's support
    np.testing.assert_allclose(sim.model.eq_solref[sim._support_ids, 0], base)
    with pytest.raises(ValueError, match="support softness scale"):
        sim.set_support_softness(0.5)


def test_pad_angle_is_zero_on_the_side_a_closing_link_moves_toward():
    # A link along -z closing about +x moves its tip toward +y: +y is its pad, -y its back, +-x its sides.
    origin, along, axis = np.zeros(3), np.array([0.0, 0.0, -1.0]), np.array([1.0, 0.0, 0.0])
    for contact, angle in (((0.0, 0.008, -0.02), 0.0), ((0.0, -0.008, -0.03), 180.0), ((0.008, 0.0, -0.01), 90.0),
                           ((-0.008, 0.0, -0.01), -90.0), ((0.004, 0.004, -0.02), 45.0)):
        assert abs(abs(pad_angle_deg(np.array(contact), origin, along, axis)) - abs(angle)) < 1e-9
        assert np.sign(pad_angle_deg(np.array(contact), origin, along, axis)) == np.sign(angle)
    # Reversing the closing axis turns the pad around.
    assert abs(pad_angle_deg(np.array([0.0, 0.008, -0.02]), origin, along, -axis)) == 180.0


def test_finger_contacts_list_a_fingers_links_with_their_place_around_the_link(hand_spec):
    sim = _sim(hand_spec)
    closed = hand_spec.clip(hand_spec.lower + 0.8 * (hand_spec.upper - hand_spec.lower))
    for _ in range(60):
        sim.step(closed)
    assert (sim.force_true() > 0.05).any()
    for finger, name in enumerate(hand_spec.finger_names):
        contacts = sim.finger_contacts(finger)
        link_bodies = {sim.model.body(sim.model.joint(hand_spec.joint_names[j]).bodyid[0]).name
                       for j in hand_spec.finger_joint_indices[finger]}
        assert contacts and all(c.link in link_bodies and c.force_n >= 0.0 for c in contacts), name
        tip_link = sim.model.body(sim.model.joint(hand_spec.joint_names[hand_spec.finger_joint_indices[finger][-1]])
                                  .bodyid[0]).name
        distal = [c for c in contacts if c.link == tip_link]
        # Closed on the cup, every finger presses it with its pad, and its sensor reads that contact's force.
        assert all(c.other == "object" and abs(c.pad_angle_deg) < 30.0 for c in distal), (name, distal)
        assert sum(c.force_n for c in distal) == pytest.approx(sim.force_true()[finger], rel=1e-6), name
    # The index's bend link turns about its abduction joint, not a flexion joint: no pad angle.
    index = hand_spec.finger_names.index("index")
    assert all(c.pad_angle_deg is None for c in sim.finger_contacts(index) if c.link.endswith("bend_link"))
