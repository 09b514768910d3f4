"""Train / validation / test splits, fixed by seed family.

A family is one object instance with its synthesised grasp; all episodes of a
family share a split, so no object instance leaks between splits. The split
of a family depends only on (split_seed, family_index).
"""
from __future__ import annotations

import hashlib

SPLITS = ("train", "val", "test")
DEFAULT_FRACTIONS = {"train": 0.8, "val": 0.1, "test": 0.1}


def check_split_name(split: str) -> str:
    if split not in SPLITS:
        raise ValueError(f"unknown split '{split}'; valid splits: {', '.join(SPLITS)}")
    return split


def split_of_family(family_index: int, split_seed: int, fractions: dict[str, float] = DEFAULT_FRACTIONS) -> str:
    """The split of family ``family_index``: a hash of (split_seed, family) against the fractions."""
    digest = hashlib.sha256(f"{split_seed}:{family_index}".encode()).digest()
    u = int.from_bytes(digest[:8], "little") / 2**64
    edge = 0.0
    for split in SPLITS:
        edge += fractions[split]
        if u < edge:
            return split
    return SPLITS[-1]
