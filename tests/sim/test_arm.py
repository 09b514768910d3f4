"""The xArm7 option: the arm model follows the facts table and carries the palm where it is sent."""
import mujoco
import numpy as np
import pytest

from reforce_core.paths import models_dir
from reforce_core.sim import HandSim
from reforce_core.sim.objects import ObjectParams
from reforce_core.sim.scene import ScenePlacement

# From docs/hardware.md.
XARM_RANGES = {"joint1": (-6.28319, 6.28319), "joint2": (-2.059, 2.0944), "joint3": (-6.28319, 6.28319),
               "joint4": (-0.19198, 3.927), "joint5": (-6.28319, 6.28319), "joint6": (-1.69297, 3.14159),
               "joint7": (-6.28319, 6.28319)}


def test_arm_limits_match_facts():
    model = mujoco.MjModel.from_xml_path(str(models_dir() / "xarm7.xml"))
    for name, (lower, upper) in XARM_RANGES.items():
        assert tuple(model.jnt_range[model.joint(name).id]) == pytest.approx((lower, upper))
        np.testing.assert_allclose(model.jnt_axis[model.joint(name).id], [0, 0, 1])


def test_arm_carries_the_palm_to_its_target(hand_spec):
    box = ObjectParams("box", (0.03, 0.03, 0.05), 0.1, 0.8, 0.005, 1.0)
    placement = ScenePlacement((0.0, 0.0, 0.3), (0.045, -0.005, 0.07))
    sim = HandSim(hand_spec, box, placement, with_arm=True)
    np.testing.assert_allclose(sim.palm_pose()[:3], placement.palm_position_m, atol=1e-6)
    for _ in range(50):
        sim.step(np.zeros(hand_spec.n_joints))
    np.testing.assert_allclose(sim.palm_pose()[:3], placement.palm_position_m, atol=2e-3)
    target = np.array(placement.palm_position_m) + np.array([0.0, 0.0, 0.03])
    sim.set_palm_pose(target, placement.palm_quat_wxyz())
    for _ in range(100):
        sim.step(np.zeros(hand_spec.n_joints))
    np.testing.assert_allclose(sim.palm_pose()[:3], target, atol=3e-3)
