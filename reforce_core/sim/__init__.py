"""MuJoCo simulation of the XHand with an object: scene, force sensing, stepping."""
from reforce_core.sim.hand_sim import HandSim, SimConfig, SimulationUnstable
from reforce_core.sim.objects import OBJECT_FAMILIES, ObjectParams
from reforce_core.sim.sensors import ForceSensorConfig

__all__ = ["HandSim", "SimConfig", "SimulationUnstable", "OBJECT_FAMILIES", "ObjectParams", "ForceSensorConfig"]
