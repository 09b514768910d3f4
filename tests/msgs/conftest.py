"""Fixtures for the wire-contract tests: the shipped hand and a tiny made-up one."""
import numpy as np
import pytest

from reforce_core.hand.spec import HandSpec, load_hand_spec


@pytest.fixture(scope="session")
def spec() -> HandSpec:
    return load_hand_spec()


@pytest.fixture(scope="session")
def tiny_spec() -> HandSpec:
    """Three joints on two fingers: proves that sizes come from the HandSpec."""
    return HandSpec.from_dict({
        "name": "tiny",
        "joint_names": ["a_base", "a_tip", "b_base"],
        "finger_names": ["a", "b"],
        "finger_joint_names": [["a_base", "a_tip"], ["b_base"]],
        "lower": [0.0, 0.0, -0.5],
        "upper": [1.0, 1.5, 0.5],
        "effort": [1.0, 1.0, 1.0],
        "velocity": [2.0, 2.0, 2.0],
        "tip_frames": ["a_tip_frame", "b_tip_frame"],
        "touch_sensors": ["a_touch", "b_touch"],
        "joint_roles": ["flexion", "flexion", "abduction"],
    })


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def pytest_configure(config):
    config.addinivalue_line("markers", "domain(n): offset of the test's private ROS_DOMAIN_ID")
