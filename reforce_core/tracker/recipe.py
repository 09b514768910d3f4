"""Training recipes: ``reforce train --config RECIPE.yaml`` reads the whole run from one file.

A training recipe (see ``reforce_core.recipes`` for ``extends`` and dotted overrides) holds:

- ``data``: the dataset folder, or a list of folders of one hand read as one source (``DatasetUnion``);
  ``out``: the run folder (both may instead come from the command line);
- ``train``: the fields of ``TrainConfig``, its ``samples``, ``policy`` and ``normalization``
  sections nested under it (anything not given keeps its default, the paper's recipe);
- ``description``: free text, for the reader.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from reforce_core.recipes import apply_overrides, check_keys, load_recipe
from reforce_core.tracker.config import TrainConfig

TRAIN_RECIPE_KEYS = ("description", "data", "out", "train")


@dataclass
class TrainRecipe:
    """One training run: the dataset folder, the run folder and the ``TrainConfig``."""

    data: str | list[str] | None
    out: str | None
    train: TrainConfig

    @classmethod
    def from_dict(cls, recipe: dict, what: str = "train recipe") -> "TrainRecipe":
        check_keys(recipe, TRAIN_RECIPE_KEYS, what)
        train = recipe.get("train") or {}
        if not isinstance(train, dict):
            raise ValueError(f"{what}: 'train' must be a mapping of TrainConfig fields")
        return cls(data=_data_paths(recipe.get("data"), what), out=_optional_path(recipe.get("out")),
                   train=TrainConfig.from_dict(train))


def _data_paths(value, what: str) -> str | list[str] | None:
    if isinstance(value, (list, tuple)):
        if not value or not all(isinstance(v, (str, Path)) for v in value):
            raise ValueError(f"{what}: 'data' must be a folder or a non-empty list of folders, got {value!r}")
        return [str(v) for v in value]
    return _optional_path(value)


def _optional_path(value) -> str | None:
    return None if value is None else str(value)


def load_train_recipe(path: Path | str | None, overrides: list[str] | tuple[str, ...] = ()) -> TrainRecipe:
    """The training recipe in ``path`` (None: the defaults) with ``dotted.key=value`` overrides applied."""
    recipe = load_recipe(path) if path is not None else {}
    return TrainRecipe.from_dict(apply_overrides(recipe, overrides), what=f"train recipe {path or '(defaults)'}")
