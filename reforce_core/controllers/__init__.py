"""Controllers that share one interface: replay, admittance and (via the tracker) ReForce."""
from reforce_core.controllers.base import Controller, Observation, ObservationBatch, Reference, ReferenceBatch
from reforce_core.controllers.registry import CONTROLLER_NAMES, make_controller

__all__ = ["Controller", "Observation", "ObservationBatch", "Reference", "ReferenceBatch", "CONTROLLER_NAMES",
           "make_controller"]
