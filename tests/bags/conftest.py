"""Fixtures of the bag data-plane tests: the shipped hand and generated episodes (cached per session)."""
import pytest

from reforce_core.hand.spec import load_hand_spec


@pytest.fixture(scope="session")
def spec():
    return load_hand_spec()


@pytest.fixture(scope="session")
def episodes(spec):
    """Generated episodes by index (seed 0), made once: 45 (test split cylinder) and two more."""
    from reforce_core.data.generator import GeneratorConfig, generate_episode

    config = GeneratorConfig()
    return {i: generate_episode(config, i, 0, spec) for i in (45, 3, 20)}
