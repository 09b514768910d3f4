"""Controllers by name: ``make_controller("replay" | "admittance" | "reforce", spec, **kwargs)``.

- ``replay``: no keyword arguments.
- ``admittance``: ``gains`` (AdmittanceGains or dict), ``gains_path`` (JSON;
  default models/admittance_gains.json when present), ``control_rate_hz``,
  ``max_step_rad``.
- ``reforce``: ``checkpoint`` (path; default models/reforce_default.pt),
  ``force_guard`` and ``envelope`` (each "checkpoint": its runtime setting, the
  default; "off"; or a ``ForceGuardConfig`` / ``ReferenceEnvelopeConfig`` dict).
  The checkpoint's HandSpec must match ``spec``.

Every controller also takes ``reference_delay_steps`` (control steps, default 0): it then acts on the
reference it was given that many steps before (``controllers.reference_delay``), an evaluation option.
"""
from __future__ import annotations

from pathlib import Path

from reforce_core.controllers.admittance import AdmittanceController
from reforce_core.controllers.admittance_rule import AdmittanceGains
from reforce_core.controllers.base import Controller
from reforce_core.controllers.reference_delay import DelayedReference, check_delay_steps
from reforce_core.controllers.reforce import FROM_CHECKPOINT, ReForceController
from reforce_core.controllers.replay import ReplayController
from reforce_core.hand.spec import HandSpec
from reforce_core.paths import models_dir

CONTROLLER_NAMES = ("replay", "admittance", "reforce")
DEFAULT_CHECKPOINT_FILE = "reforce_default.pt"


def default_checkpoint_path() -> Path:
    return models_dir() / DEFAULT_CHECKPOINT_FILE


def check_controller_name(name: str) -> str:
    if name not in CONTROLLER_NAMES:
        raise ValueError(f"unknown controller '{name}'; valid controllers: {', '.join(CONTROLLER_NAMES)}")
    return name


def make_controller(name: str, spec: HandSpec, **kwargs) -> Controller:
    """Build the controller ``name`` for hand ``spec``; unknown names list the valid ones."""
    check_controller_name(name)
    delay_steps = check_delay_steps(kwargs.pop("reference_delay_steps", 0))
    controller = _make_undelayed(name, spec, **kwargs)
    return DelayedReference(controller, delay_steps) if delay_steps else controller


def _make_undelayed(name: str, spec: HandSpec, **kwargs) -> Controller:
    if name == "replay":
        if kwargs:
            raise ValueError(f"the replay controller takes no options, got {', '.join(sorted(kwargs))}")
        return ReplayController(spec)
    if name == "admittance":
        gains = kwargs.pop("gains", None)
        gains_path = kwargs.pop("gains_path", None)
        if isinstance(gains, dict):
            gains = AdmittanceGains.from_dict(gains)
        if gains is None and gains_path is not None:
            gains = AdmittanceGains.load(gains_path)
        return AdmittanceController(spec, gains=gains, **kwargs)
    checkpoint = kwargs.pop("checkpoint", None) or default_checkpoint_path()
    if not Path(checkpoint).exists():
        raise FileNotFoundError(f"ReForce checkpoint {checkpoint} does not exist (train one, or pass --checkpoint)")
    force_guard = kwargs.pop("force_guard", FROM_CHECKPOINT)
    envelope = kwargs.pop("envelope", FROM_CHECKPOINT)
    if kwargs:
        raise ValueError(f"the reforce controller takes only a checkpoint, a force_guard and an envelope, "
                         f"got {', '.join(sorted(kwargs))}")
    return ReForceController.from_checkpoint(checkpoint, spec=spec, force_guard=force_guard, envelope=envelope)
