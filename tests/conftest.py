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


@pytest.fixture(scope="session")
def load_script():
    """A loader of ``scripts/NAME.py`` as a module (the scripts are not a package): ``load_script("compare_runs")``."""
    import importlib.util
    from pathlib import Path

    folder = Path(__file__).resolve().parents[1] / "scripts"

    def load(name: str):
        spec = importlib.util.spec_from_file_location(name, folder / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module

    return load
