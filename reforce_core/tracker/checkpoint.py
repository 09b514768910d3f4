"""Self-describing tracker checkpoints (``.pt``).

A checkpoint is ``torch.save`` of a dict holding plain Python types and
tensors only, so ``torch.load(..., weights_only=True)`` reads it:

- ``format`` ("reforce-tracker"), ``format_version``, ``package_version``
  (reforce_core.__version__), ``kind`` ("final" or "epoch"), ``epoch``
  (epochs completed);
- ``hand_spec`` (HandSpec.to_dict()) and ``hand_spec_hash``;
- ``input_variant``, ``model_config`` (layout, widths, bound, input width);
- ``training_config`` (TrainConfig.to_dict(), which holds the sample,
  policy and normalisation configs);
- ``normalization`` (InputNormalizer.to_dict());
- ``dataset_summary`` (the source's ``summary()``, JSON-ready);
- ``state_dict`` (the policy's weights), ``history`` (per-epoch losses);
- epoch checkpoints also hold ``optimizer_state`` and ``torch_rng_state``
  so that a run resumes exactly.
"""
from __future__ import annotations

import json
import os
import pickle
import zipfile
from pathlib import Path

import numpy as np

import reforce_core
from reforce_core.hand.spec import HandSpec, HandSpecError

CHECKPOINT_FORMAT = "reforce-tracker"
CHECKPOINT_FORMAT_VERSION = 1
REQUIRED_KEYS = ("format_version", "hand_spec", "hand_spec_hash", "input_variant", "model_config",
                 "training_config", "normalization", "state_dict")


class CheckpointError(ValueError):
    """A file is not a readable ReForce tracker checkpoint (corrupt, foreign or too new)."""


def json_ready(value):
    """``value`` with numpy types, tuples, sets and paths turned into plain JSON types."""
    def default(obj):
        if isinstance(obj, np.generic):
            return obj.item()
        if isinstance(obj, np.ndarray):
            return obj.tolist()
        if isinstance(obj, (set, frozenset)):
            return sorted(obj)
        if isinstance(obj, Path):
            return str(obj)
        return repr(obj)
    return json.loads(json.dumps(value, default=default))


def checkpoint_payload(*, state_dict: dict, hand_spec: HandSpec, model_config: dict, training_config: dict,
                       normalization: dict, dataset_summary: dict, history: dict, epoch: int,
                       kind: str = "final", optimizer_state: dict | None = None, torch_rng_state=None) -> dict:
    payload = {
        "format": CHECKPOINT_FORMAT,
        "format_version": CHECKPOINT_FORMAT_VERSION,
        "package_version": reforce_core.__version__,
        "kind": kind,
        "epoch": int(epoch),
        "hand_spec": hand_spec.to_dict(),
        "hand_spec_hash": hand_spec.hash,
        "input_variant": model_config["input_variant"],
        "model_config": json_ready(model_config),
        "training_config": json_ready(training_config),
        "normalization": json_ready(normalization),
        "dataset_summary": json_ready(dataset_summary),
        "history": json_ready(history),
        "state_dict": {k: v.detach().cpu().clone() for k, v in state_dict.items()},
    }
    if optimizer_state is not None:
        payload["optimizer_state"] = optimizer_state
    if torch_rng_state is not None:
        payload["torch_rng_state"] = torch_rng_state
    return payload


def save_checkpoint(path: Path | str, payload: dict) -> Path:
    """Write atomically (temporary file, then rename)."""
    import torch

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(path.name + ".tmp")
    torch.save(payload, temporary)
    os.replace(temporary, path)
    return path


def load_checkpoint(path: Path | str) -> dict:
    """Read and check a checkpoint; CheckpointError (a ValueError) unless it is a sound ReForce one."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, zipfile.BadZipFile, RuntimeError, EOFError, OSError, ValueError,
            AttributeError, TypeError, KeyError, IndexError) as err:
        first_line = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise CheckpointError(f"{path} is not a readable ReForce tracker checkpoint (corrupt or foreign file): "
                              f"{first_line}") from None
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise CheckpointError(f"{path} is not a ReForce tracker checkpoint (format {found!r}, "
                              f"expected {CHECKPOINT_FORMAT!r})")
    missing = [k for k in REQUIRED_KEYS if k not in payload]
    if missing:
        raise CheckpointError(f"{path} lacks checkpoint fields: {', '.join(missing)}")
    version = payload["format_version"]
    if not isinstance(version, int) or version > CHECKPOINT_FORMAT_VERSION or version < 1:
        raise CheckpointError(f"{path} is checkpoint format version {version!r}; this code reads "
                              f"versions up to {CHECKPOINT_FORMAT_VERSION}")
    try:
        spec = HandSpec.from_dict(payload["hand_spec"])
    except (HandSpecError, ValueError, TypeError) as err:
        raise CheckpointError(f"{path}: its hand description is malformed: {err}") from None
    if spec.hash != payload["hand_spec_hash"]:
        raise CheckpointError(f"{path}: its hand description does not match its hand_spec_hash (damaged file)")
    return payload


def checkpoint_hand_spec(payload: dict) -> HandSpec:
    return HandSpec.from_dict(payload["hand_spec"])
