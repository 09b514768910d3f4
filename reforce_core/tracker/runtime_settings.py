"""A tracker checkpoint's runtime settings: the safety layers that run around the policy.

``runtime_settings`` in a checkpoint is a dict with the keys of ``RUNTIME_LAYERS`` (each a config dict,
or None for off). ``load_runtime_settings`` reads and validates one from YAML (config/runtime/).
"""
from __future__ import annotations

from pathlib import Path

import yaml

from reforce_core.tracker.force_guard import ForceGuardConfig
from reforce_core.tracker.reference_envelope import ReferenceEnvelopeConfig

RUNTIME_LAYERS = {"force_guard": ForceGuardConfig, "reference_envelope": ReferenceEnvelopeConfig}


def validate_runtime_settings(settings: dict, source: str = "runtime settings") -> dict:
    """The settings with every layer present (None = off) and each config validated; ValueError names
    the source and what is wrong."""
    if not isinstance(settings, dict):
        raise ValueError(f"{source}: expected a mapping with keys {', '.join(RUNTIME_LAYERS)}, got {settings!r}")
    unknown = set(settings) - set(RUNTIME_LAYERS)
    if unknown:
        raise ValueError(f"{source}: unknown runtime layer(s) {', '.join(sorted(unknown))}; "
                         f"known: {', '.join(RUNTIME_LAYERS)}")
    out = {}
    for key, config_type in RUNTIME_LAYERS.items():
        try:
            config = config_type.from_dict(settings.get(key))
        except (TypeError, ValueError) as err:
            raise ValueError(f"{source}: {key}: {err}") from None
        out[key] = None if config is None else config.to_dict()
    return out


def load_runtime_settings(path: Path | str) -> dict:
    """Read and validate a runtime-settings YAML file."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as err:
        raise ValueError(f"cannot read runtime settings {path}: {err}") from None
    return validate_runtime_settings(data or {}, source=str(path))
