"""Self-describing ACT checkpoints (``.pt``), in the tracker checkpoints' style.

``torch.save`` of a dict of plain types and tensors (``weights_only=True`` reads it):

- ``format`` ("reforce-act"), ``format_version``, ``package_version``;
- ``task`` (e.g. "paper_cup", "tongs");
- ``hand_spec`` (HandSpec.to_dict()) and ``hand_spec_hash``;
- ``model_config`` (ACTConfig.to_dict()), ``training_config`` (ACTTrainConfig.to_dict());
- ``normalization`` (ACTNormalizer.to_dict());
- ``dataset_summary``: demonstrations, their lengths, control rate, the nominal duration (s) that
  drives the phase clock, and the mean task timeline as fractions of the duration;
- ``state_dict``, ``history`` (per-epoch losses).

``load_act_checkpoint(path, task=..., spec=...)`` refuses a checkpoint made for another task or
another hand, naming both.
"""
from __future__ import annotations

import pickle
import zipfile
from pathlib import Path

import torch

import reforce_core
from reforce_core.act.config import ACTConfig
from reforce_core.act.model import ACTPolicy
from reforce_core.act.normalization import ACTNormalizer
from reforce_core.hand.spec import HandSpec, HandSpecError
from reforce_core.tracker.checkpoint import json_ready

ACT_CHECKPOINT_FORMAT = "reforce-act"
ACT_CHECKPOINT_VERSION = 1
REQUIRED_KEYS = ("format_version", "task", "hand_spec", "hand_spec_hash", "model_config", "normalization",
                 "dataset_summary", "state_dict")


class ACTCheckpointError(ValueError):
    """Not a readable ACT checkpoint, or one made for another task or hand."""


WEIGHT_DTYPES = {"float32": torch.float32, "float16": torch.float16}


def act_checkpoint_payload(*, task: str, state_dict: dict, hand_spec: HandSpec, model_config: ACTConfig,
                           training_config: dict, normalizer: ACTNormalizer, dataset_summary: dict,
                           history: dict, weight_dtype: str = "float32") -> dict:
    """``weight_dtype`` "float16" halves the file (the shipped checkpoints); loading casts back to float32."""
    if weight_dtype not in WEIGHT_DTYPES:
        raise ValueError(f"weight_dtype must be one of {', '.join(WEIGHT_DTYPES)}, got {weight_dtype!r}")
    return {
        "format": ACT_CHECKPOINT_FORMAT,
        "format_version": ACT_CHECKPOINT_VERSION,
        "package_version": reforce_core.__version__,
        "task": str(task),
        "hand_spec": hand_spec.to_dict(),
        "hand_spec_hash": hand_spec.hash,
        "model_config": model_config.to_dict(),
        "training_config": json_ready(training_config),
        "normalization": normalizer.to_dict(),
        "dataset_summary": json_ready(dataset_summary),
        "history": json_ready(history),
        "weight_dtype": weight_dtype,
        "state_dict": {k: v.detach().cpu().to(WEIGHT_DTYPES[weight_dtype]).clone() for k, v in state_dict.items()},
    }


def load_act_checkpoint(path: Path | str, task: str | None = None, spec: HandSpec | None = None) -> dict:
    """Read and check an ACT checkpoint. ``task``/``spec``: refuse one made for another task or hand."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"ACT checkpoint {path} does not exist")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, zipfile.BadZipFile, RuntimeError, EOFError, OSError, ValueError,
            AttributeError, TypeError, KeyError, IndexError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ACTCheckpointError(f"{path} is not a readable ACT checkpoint: {first}") from None
    if not isinstance(payload, dict) or payload.get("format") != ACT_CHECKPOINT_FORMAT:
        found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise ACTCheckpointError(f"{path} is not an ACT checkpoint (format {found!r}, expected "
                                 f"{ACT_CHECKPOINT_FORMAT!r})")
    missing = [k for k in REQUIRED_KEYS if k not in payload]
    if missing:
        raise ACTCheckpointError(f"{path} lacks ACT checkpoint fields: {', '.join(missing)}")
    version = payload["format_version"]
    if not isinstance(version, int) or not 1 <= version <= ACT_CHECKPOINT_VERSION:
        raise ACTCheckpointError(f"{path} is ACT checkpoint version {version!r}; this code reads up to "
                                 f"{ACT_CHECKPOINT_VERSION}")
    try:
        trained_for = HandSpec.from_dict(payload["hand_spec"])
    except (HandSpecError, ValueError, TypeError, KeyError) as err:
        raise ACTCheckpointError(f"{path}: its hand description is malformed: {err}") from None
    if trained_for.hash != payload["hand_spec_hash"]:
        raise ACTCheckpointError(f"{path}: its hand description does not match its hand_spec_hash (damaged file)")
    if task is not None and payload["task"] != task:
        raise ACTCheckpointError(f"{path} is an ACT policy for task '{payload['task']}', not for task '{task}'")
    if spec is not None and spec.hash != trained_for.hash:
        raise ACTCheckpointError(f"{path} was trained for hand '{trained_for.name}' (hash {trained_for.hash[:12]}), "
                                 f"not for hand '{spec.name}' (hash {spec.hash[:12]})")
    return payload


def policy_from_payload(payload: dict) -> tuple[ACTPolicy, ACTNormalizer, ACTConfig]:
    """The policy (eval mode, CPU), its normalisation and its config from a loaded payload."""
    config = ACTConfig.from_dict(payload["model_config"])
    spec = HandSpec.from_dict(payload["hand_spec"])
    policy = ACTPolicy(spec.n_joints, spec.n_fingers, config)
    policy.load_state_dict({k: v.to(torch.float32) for k, v in payload["state_dict"].items()})
    policy.eval()
    return policy, ACTNormalizer.from_dict(payload["normalization"]), config
