"""Controllers by name: ``make_controller("replay" | "admittance" | "reforce", spec, **kwargs)``.

- ``replay``: no keyword arguments.
- ``admittance``: ``gains`` (AdmittanceGains or dict), ``gains_path`` (JSON;
  default models/admittance_gains.json when present), ``control_rate_hz``,
  ``max_step_rad``.
- ``reforce``: ``checkpoint`` (path; default models/reforce_default.pt) and any
  keyword the tracker's ``ReForceController`` accepts (e.g. ``device``). The
  checkpoint's HandSpec must match ``spec``.
"""
from __future__ import annotations

import importlib
from pathlib import Path

from reforce_core.controllers.base import Controller
from reforce_core.hand.spec import HandSpec
from reforce_core.paths import models_dir

CONTROLLER_NAMES = ("replay", "admittance", "reforce")
DEFAULT_CHECKPOINT_FILE = "reforce_default.pt"
# Where the tracker package's Controller adapter may live (first found wins).
_REFORCE_ADAPTER_MODULES = ("reforce_core.tracker.controller", "reforce_core.tracker.runtime")


def default_checkpoint_path() -> Path:
    return models_dir() / DEFAULT_CHECKPOINT_FILE


def check_controller_name(name: str) -> str:
    if name not in CONTROLLER_NAMES:
        raise ValueError(f"unknown controller '{name}'; valid controllers: {', '.join(CONTROLLER_NAMES)}")
    return name


def reforce_adapter_class():
    """The tracker package's ``ReForceController`` class."""
    errors = []
    for module_name in _REFORCE_ADAPTER_MODULES:
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as err:
            errors.append(str(err))
            continue
        if hasattr(module, "ReForceController"):
            return module.ReForceController
    raise ValueError("the 'reforce' controller needs reforce_core.tracker's ReForceController, which is not "
                     f"available ({'; '.join(errors) or 'no adapter class found'})")


def make_controller(name: str, spec: HandSpec, **kwargs) -> Controller:
    """Build the controller ``name`` for hand ``spec``; unknown names list the valid ones."""
    check_controller_name(name)
    if name == "replay":
        from reforce_core.controllers.replay import ReplayController

        if kwargs:
            raise ValueError(f"the replay controller takes no options, got {', '.join(sorted(kwargs))}")
        return ReplayController(spec)
    if name == "admittance":
        from reforce_core.controllers.admittance import AdmittanceController
        from reforce_core.controllers.admittance_rule import AdmittanceGains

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
    adapter = reforce_adapter_class()
    if hasattr(adapter, "from_checkpoint"):
        return adapter.from_checkpoint(checkpoint, spec=spec, **kwargs)
    return adapter(spec, checkpoint, **kwargs)
