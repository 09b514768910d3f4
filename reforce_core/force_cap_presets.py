"""Task force-cap presets: one file per task with the force cap chosen for it, read by the nodes and the evaluation.

A preset holds the live loop's force-cap settings (``LiveLoopConfig``) and the reference server's slow approach
(``reforce_core.act.approach.ApproachLimitConfig``) that were chosen for one learned-reference task. It is a ROS 2
parameters file, ``config/force_cap/<task>.yaml``, whose ``/**`` section (every node) holds node parameters:

* the controller nodes' (tracker_node, admittance_node) ``force_cap_n`` and ``cap_*`` parameters, with the nodes'
  conventions: 0 turns ``cap_backoff_max_lag_rad``, ``cap_lookahead_from_n``, ``cap_max_lead_rad``,
  ``cap_contact_step_rad``, ``cap_stall_lead_rad`` and ``cap_stall_ref_below_n`` off, a negative
  ``cap_lead_above_n`` limits every finger always;
* act_node's ``approach_rate_rad``, ``approach_force_n``, ``approach_preview_steps`` and
  ``approach_contact_closure_rad`` (one value per finger, 0 = off for that finger).

A node takes the parameters it declares and ignores the rest, so one file serves the whole graph::

    tracker_node --ros-args --params-file config/tracker.yaml --params-file config/force_cap/tongs.yaml
    act_node --ros-args --params-file config/act_server.yaml --params-file config/force_cap/tongs.yaml

and ``reforce eval-learned --task tongs --cap-preset tongs`` evaluates the same settings in process
(``load_force_cap_preset``; flags given beside it override single settings).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import yaml

from reforce_core.act.approach import ApproachLimitConfig
from reforce_core.live_loop import LiveLoopConfig
from reforce_core.paths import shipped_dir

PRESET_FOLDER = "force_cap"
"""The presets' folder inside the shipped config folder."""

ALL_NODES_KEY = "/**"

# How a controller node's parameter value maps to the LiveLoopConfig field of the same name.
_FORCE_CAP = "one or per finger"        # force_cap_value
_BOOLEAN = "true or false"
_SAME = "same"
_ZERO_IS_OFF = "zero is off"            # 0 -> None
_NEGATIVE_IS_ALL = "negative is all"    # < 0 -> None
CAP_PARAMETERS: dict[str, str] = {
    "force_cap_n": _FORCE_CAP,
    "cap_backoff_rad": _SAME,
    "cap_backoff_gain_rad_per_n": _SAME,
    "cap_hold_fraction": _SAME,
    "cap_backoff_from_observed": _BOOLEAN,
    "cap_backoff_max_lag_rad": _ZERO_IS_OFF,
    "cap_lookahead_steps": _SAME,
    "cap_lookahead_from_n": _ZERO_IS_OFF,
    "cap_max_lead_rad": _ZERO_IS_OFF,
    "cap_lead_above_n": _NEGATIVE_IS_ALL,
    "cap_contact_step_rad": _ZERO_IS_OFF,
    "cap_lead_hold_s": _SAME,
    "cap_lead_whole_hand": _BOOLEAN,
    "cap_anti_windup": _BOOLEAN,
    "cap_stall_lead_rad": _ZERO_IS_OFF,
    "cap_stall_speed_rad": _SAME,
    "cap_stall_below_n": _SAME,
    "cap_stall_ref_below_n": _ZERO_IS_OFF,
}
"""The controller nodes' force-cap parameters (also LiveLoopConfig's field names) and their value conventions."""

APPROACH_PARAMETERS: dict[str, str] = {
    "approach_rate_rad": "closing_rate_rad",
    "approach_force_n": "expect_force_n",
    "approach_preview_steps": "preview_steps",
    "approach_contact_closure_rad": "contact_closure_rad",
}
"""act_node's slow-approach parameters -> ApproachLimitConfig's fields."""


class ForceCapPresetError(ValueError):
    """A force-cap preset that is missing, unreadable or holds a setting that is not one."""


def force_cap_value(value: Any, n_fingers: int, finger_names: tuple[str, ...] | None = None
                    ) -> tuple[float, ...] | float | None:
    """A ``force_cap_n`` parameter value (None or an empty list: no cap; one number; or one per finger, N) as
    ``LiveLoopConfig.force_cap_n``. ValueError for another count of values or a value that is not a number."""
    if value is None:
        return None
    if isinstance(value, bool):
        raise ValueError(f"force_cap_n must be Newtons, got {value!r}")
    if isinstance(value, (int, float)):
        return float(value)
    try:
        caps = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"force_cap_n must be one number or one per finger (N), got {value!r}") from None
    if not caps:
        return None
    if len(caps) == 1:
        return caps[0]
    if len(caps) != n_fingers:
        names = f" (fingers {', '.join(finger_names)})" if finger_names else ""
        raise ValueError(f"force_cap_n needs 1 or {n_fingers} values{names}, got {len(caps)}")
    return caps


def live_loop_cap_settings(parameters: Mapping[str, Any], n_fingers: int,
                           finger_names: tuple[str, ...] | None = None) -> dict[str, Any]:
    """``LiveLoopConfig`` keyword arguments from controller-node force-cap parameter values (any subset of
    CAP_PARAMETERS, node conventions; see the module docstring). ValueError names an unknown parameter."""
    settings: dict[str, Any] = {}
    for name, value in parameters.items():
        if name not in CAP_PARAMETERS:
            raise ValueError(f"unknown force-cap parameter {name!r}; known: {', '.join(CAP_PARAMETERS)}")
        rule = CAP_PARAMETERS[name]
        if rule == _FORCE_CAP:
            settings[name] = force_cap_value(value, n_fingers, finger_names)
        elif rule == _BOOLEAN:
            if not isinstance(value, bool):
                raise ValueError(f"{name} must be true or false, got {value!r}")
            settings[name] = value
        else:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
            value = float(value)
            if rule == _ZERO_IS_OFF and value == 0:
                value = None
            elif rule == _NEGATIVE_IS_ALL and value < 0:
                value = None
            settings[name] = value
    return settings


def approach_settings(parameters: Mapping[str, Any]) -> dict[str, Any]:
    """act_node's slow-approach parameter values (any subset of APPROACH_PARAMETERS), checked and typed: floats,
    an int preview, a tuple of per-finger closures. ``LearnedEvalConfig`` has fields of the same names;
    ``ApproachLimitConfig`` takes them through APPROACH_PARAMETERS."""
    settings: dict[str, Any] = {}
    for name, value in parameters.items():
        if name not in APPROACH_PARAMETERS:
            raise ValueError(f"unknown slow-approach parameter {name!r}; known: {', '.join(APPROACH_PARAMETERS)}")
        if name == "approach_contact_closure_rad":
            if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
                raise ValueError(f"{name} must be a list of closures (rad, one per finger), got {value!r}")
            values = list(value)
            if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in values):
                raise ValueError(f"{name} must be finite numbers (rad, one per finger), got {value!r}")
            settings[name] = tuple(float(v) for v in values)
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{name} must be a finite number, got {value!r}")
        settings[name] = int(value) if name == "approach_preview_steps" else float(value)
    return settings


@dataclass(frozen=True)
class ForceCapPreset:
    """A loaded preset: path; parameters (the file's node parameters, by name); cap (``LiveLoopConfig`` keyword
    arguments); approach (act_node's slow-approach parameters, also ``LearnedEvalConfig``'s field names; empty
    where the file sets none)."""

    path: Path
    parameters: dict[str, Any]
    cap: dict[str, Any] = field(default_factory=dict)
    approach: dict[str, Any] = field(default_factory=dict)


def preset_path(name_or_path: str | Path) -> Path:
    """The file of a preset: a path to a YAML file, or a task name looked up in the shipped config/force_cap/."""
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml") or candidate.parent != Path("."):
        if not candidate.is_file():
            raise ForceCapPresetError(f"force-cap preset {candidate} does not exist")
        return candidate
    folder = shipped_dir("config") / PRESET_FOLDER
    path = folder / f"{name_or_path}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in folder.glob("*.yaml"))
        raise ForceCapPresetError(f"no force-cap preset named {name_or_path!r} in {folder}; shipped presets: "
                                  f"{', '.join(known) or 'none'} (or give a path to a .yaml file)")
    return path


def load_force_cap_preset(name_or_path: str | Path, n_fingers: int,
                          finger_names: tuple[str, ...] | None = None) -> ForceCapPreset:
    """Read a preset (a task name or a path; ``preset_path``) for a hand of ``n_fingers`` fingers.
    ForceCapPresetError names the file and what is wrong with it: not YAML, no ``/**: ros__parameters``
    section, a parameter that is neither a force-cap nor a slow-approach one, one of them missing (a preset
    sets them all), no cap, or a value that is not valid (checked by building the configs)."""
    path = preset_path(name_or_path)
    try:
        document = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise ForceCapPresetError(f"force-cap preset {path} is not readable YAML: {err}") from err
    section = document.get(ALL_NODES_KEY) if isinstance(document, dict) else None
    parameters = section.get("ros__parameters") if isinstance(section, dict) else None
    if not isinstance(parameters, dict) or not parameters:
        raise ForceCapPresetError(f"force-cap preset {path} needs a '{ALL_NODES_KEY}: ros__parameters:' section "
                                  "with the settings (a ROS 2 parameters file for every node)")
    unknown = sorted(set(parameters) - set(CAP_PARAMETERS) - set(APPROACH_PARAMETERS))
    if unknown:
        raise ForceCapPresetError(f"force-cap preset {path}: unknown parameter(s) {', '.join(unknown)}; a preset "
                                  f"holds {', '.join(CAP_PARAMETERS)} and {', '.join(APPROACH_PARAMETERS)}")
    missing = [name for name in (*CAP_PARAMETERS, *APPROACH_PARAMETERS) if name not in parameters]
    if missing:
        raise ForceCapPresetError(f"force-cap preset {path} does not set {', '.join(missing)}: a preset sets every "
                                  "force-cap and slow-approach parameter, so that it means the same after any node's "
                                  "own parameter file")
    if parameters["force_cap_n"] is None:
        raise ForceCapPresetError(f"force-cap preset {path} sets no force_cap_n (N)")
    try:
        cap = live_loop_cap_settings({k: v for k, v in parameters.items() if k in CAP_PARAMETERS}, n_fingers,
                                     finger_names)
        approach = approach_settings({k: v for k, v in parameters.items() if k in APPROACH_PARAMETERS})
        LiveLoopConfig(**cap)
        ApproachLimitConfig(**{APPROACH_PARAMETERS[k]: v for k, v in approach.items()})
        closures = approach["approach_contact_closure_rad"]
        if len(closures) != n_fingers:
            names = f" ({', '.join(finger_names)})" if finger_names else ""
            raise ValueError(f"approach_contact_closure_rad needs {n_fingers} values, one per finger{names}; 0 = "
                             f"off; got {len(closures)}")
    except ValueError as err:
        raise ForceCapPresetError(f"force-cap preset {path}: {err}") from err
    return ForceCapPreset(path=path, parameters=dict(parameters), cap=cap, approach=approach)


def node_cap_parameters(config) -> dict[str, Any]:
    """The controller-node parameter values (node conventions) of the force-cap settings of ``config`` (a
    ``LiveLoopConfig`` or anything with its cap fields, e.g. ``LearnedEvalConfig``): the inverse of
    ``live_loop_cap_settings``. Without a cap, force_cap_n is left out (the node's "unset")."""
    parameters: dict[str, Any] = {}
    for name, rule in CAP_PARAMETERS.items():
        value = getattr(config, name)
        if rule == _FORCE_CAP:
            if value is not None:
                parameters[name] = [float(v) for v in value] if isinstance(value, (list, tuple)) else float(value)
        elif rule == _BOOLEAN:
            parameters[name] = bool(value)
        elif value is None:
            parameters[name] = -1.0 if rule == _NEGATIVE_IS_ALL else 0.0
        else:
            parameters[name] = float(value)
    return parameters
