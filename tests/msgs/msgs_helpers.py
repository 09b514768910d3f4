"""Sample data for the wire-contract tests (a module name unique across tests/)."""
import numpy as np

from reforce_core.hand.spec import HandSpec


def random_q(spec: HandSpec, rng) -> np.ndarray:
    """Joint angles (rad) drawn inside the limits."""
    return spec.lower + (spec.upper - spec.lower) * rng.random(spec.n_joints)


def random_force(spec: HandSpec, rng) -> np.ndarray:
    """Forces (N) that float32 represents exactly, so round trips compare with ==."""
    return (rng.random(spec.n_fingers) * 3.0).astype(np.float32).astype(np.float64)
