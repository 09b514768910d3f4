"""Where shipped files (models, bags, config) live, in a checkout and when installed."""
from __future__ import annotations

import os
import sys
from pathlib import Path

_PACKAGE_SHARE = "reforce_ros"
DEFAULT_BAG_NAME = "cylinder_offset"
"""The shipped reference bag the demo and the player use by default (in bags/)."""


class ShippedFileNotFound(FileNotFoundError):
    """A shipped file (model, bag) could not be located."""


def _candidate_roots() -> list[Path]:
    roots: list[Path] = []
    env = os.environ.get("REFORCE_SHARE_DIR")
    if env:
        roots.append(Path(env))
    # A source checkout or editable install: the repo root sits above this package.
    roots.append(Path(__file__).resolve().parent.parent)
    # A colcon / pip install: data_files land in <prefix>/share/reforce_ros.
    roots.append(Path(sys.prefix) / "share" / _PACKAGE_SHARE)
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            roots.append(Path(prefix) / "share" / _PACKAGE_SHARE)
    return roots


def shipped_dir(name: str) -> Path:
    """Return the shipped folder ``name`` ("models", "bags", "config")."""
    for root in _candidate_roots():
        candidate = root / name
        if candidate.is_dir():
            return candidate
    tried = ", ".join(str(r / name) for r in _candidate_roots())
    raise ShippedFileNotFound(f"shipped folder '{name}' not found; looked in: {tried} "
                              "(set REFORCE_SHARE_DIR to the folder holding it)")


def models_dir() -> Path:
    return shipped_dir("models")


def bags_dir() -> Path:
    return shipped_dir("bags")


def default_bag() -> Path:
    """The shipped default reference bag (a folder with the bag and its scene.json)."""
    return bags_dir() / DEFAULT_BAG_NAME
