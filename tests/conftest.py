"""Shared fixtures. Tests use the shipped models/ through load_hand_spec()."""
import os

import pytest

# Keep numeric libraries to one thread per test process: CI has 2 cores.
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")


@pytest.fixture(scope="session")
def hand_spec():
    from reforce_core.hand import load_hand_spec

    return load_hand_spec()
