"""Recipe files: a job's whole configuration as YAML, with dotted overrides from the command line.

A recipe is a YAML mapping. ``extends: OTHER.yaml`` (a path relative to the recipe) starts from
another recipe and merges this one over it, mapping by mapping (a list or a value replaces the one
below). Overrides are ``dotted.key=value`` strings (``train.seed=1``, ``train.samples.mixture=[0.5,
0.4, 0.1]``); the value is read as YAML, so numbers, booleans, lists and ``null`` mean what they
say. Which keys exist is decided by the job that reads the recipe (its config dataclasses refuse
unknown fields); this module only reads, merges and overrides. Relative paths inside a recipe
(datasets, outputs) are taken from the working directory, as on the command line.
"""
from __future__ import annotations

from pathlib import Path

import yaml

EXTENDS_KEY = "extends"


class RecipeError(ValueError):
    """A recipe file or an override is malformed; the message names the file or the key."""


def merge(base: dict, over: dict) -> dict:
    """``over`` merged into a copy of ``base``: mappings merge key by key, anything else replaces."""
    merged = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def load_recipe(path: Path | str, _seen: tuple[Path, ...] = ()) -> dict:
    """The recipe in ``path`` (YAML), with the recipes it ``extends`` merged beneath it."""
    path = Path(path)
    resolved = path.resolve()
    if resolved in _seen:
        raise RecipeError(f"recipe {path} extends itself (through {' -> '.join(str(p) for p in _seen)})")
    try:
        text = path.read_text()
    except OSError as err:
        raise RecipeError(f"cannot read recipe {path}: {err.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise RecipeError(f"recipe {path} is not valid YAML: {str(err).splitlines()[0]}") from None
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise RecipeError(f"recipe {path} must hold a mapping of keys to values")
    parent = data.pop(EXTENDS_KEY, None)
    if parent is None:
        return data
    if not isinstance(parent, str):
        raise RecipeError(f"recipe {path}: '{EXTENDS_KEY}' must name one recipe file, got {parent!r}")
    return merge(load_recipe(path.parent / parent, _seen + (resolved,)), data)


def parse_override(text: str) -> tuple[list[str], object]:
    """``"a.b.c=value"`` -> (["a", "b", "c"], value read as YAML)."""
    key, sep, raw = text.partition("=")
    keys = key.strip().split(".")
    if not sep or not all(k.strip() for k in keys):
        raise RecipeError(f"override {text!r} must look like dotted.key=value (e.g. train.seed=1)")
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError as err:
        raise RecipeError(f"override {text!r}: the value is not valid YAML: {str(err).splitlines()[0]}") from None
    return [k.strip() for k in keys], value


def apply_overrides(recipe: dict, overrides: list[str] | tuple[str, ...]) -> dict:
    """A copy of ``recipe`` with each ``dotted.key=value`` override set (mappings on the way are made)."""
    result = merge({}, recipe)
    for text in overrides or ():
        keys, value = parse_override(text)
        node = result
        for depth, key in enumerate(keys[:-1]):
            child = node.get(key)
            if child is None:
                child = node[key] = {}
            elif not isinstance(child, dict):
                raise RecipeError(f"override {text!r}: '{'.'.join(keys[:depth + 1])}' is a value, not a mapping")
            else:
                child = node[key] = dict(child)
            node = child
        node[keys[-1]] = value
    return result


def check_keys(recipe: dict, allowed: tuple[str, ...], what: str) -> None:
    """Refuse top-level keys outside ``allowed`` (naming them and the valid ones)."""
    unknown = sorted(set(recipe) - set(allowed))
    if unknown:
        raise RecipeError(f"{what}: unknown keys {', '.join(unknown)}; valid: {', '.join(allowed)}")
