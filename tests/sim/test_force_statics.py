"""A fingertip pressed on a fixed box reads the normal force that statics predicts."""
from xml.etree import ElementTree as ET

import mujoco
import numpy as np


def _pressing_scene(hand_spec) -> mujoco.MjModel:
    root = ET.parse(hand_spec.mjcf_path).getroot()
    root.find("option").set("gravity", "0 0 0")
    world = root.find("worldbody")
    # A frictionless wall in front of the straight index finger's distal pad (base frame: fingers
    # along +z, flexion moves the tips toward +x).
    ET.SubElement(world, "geom", name="wall", type="box", pos="0.03 0.0265 0.19", size="0.01 0.02 0.03",
                  contype="1", conaffinity="1", condim="1")
    return mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))


def test_pressed_fingertip_reads_statics_force(hand_spec):
    model = _pressing_scene(hand_spec)
    data = mujoco.MjData(model)
    distal = "right_hand_index_joint2"
    # Command the distal joint far past the wall: its actuator saturates at the effort limit.
    data.ctrl[model.actuator(distal).id] = 1.5
    mujoco.mj_step(model, data, nstep=1500)
    assert data.ncon > 0
    torque = float(data.actuator_force[model.actuator(distal).id])
    assert abs(torque) == np.float64(hand_spec.effort[hand_spec.joint_index(distal)])

    finger_body = model.body("right_hand_index_rota_link2").id
    wall = model.geom("wall").id
    dof = model.joint(distal).dofadr[0]
    wall_contacts = [i for i in range(data.ncon) if wall in (data.contact[i].geom1, data.contact[i].geom2)]
    assert len(wall_contacts) == 1, "one contact point makes the distal-joint statics well-posed"
    predicted = 0.0
    for i in wall_contacts:
        contact = data.contact[i]
        wrench = np.zeros(6)
        mujoco.mj_contactForce(model, data, i, wrench)
        normal = contact.frame[:3]  # points from geom1 to geom2
        jacp = np.zeros((3, model.nv))
        mujoco.mj_jac(model, data, jacp, None, contact.pos, finger_body)
        # Force on the finger is along the normal away from the wall.
        into_finger = normal if contact.geom2 != wall else -normal
        # Statics of the distal joint: actuator torque = -(J^T f) for a normal force f along into_finger.
        predicted += -torque / float(jacp[:, dof] @ into_finger)
    measured = float(data.sensordata[model.sensor("index_touch").adr[0]])
    assert measured > 0.5
    assert abs(measured - predicted) <= 0.10 * predicted, (measured, predicted)
