"""How far the evaluation's reference F* runs ahead of the force that E_F is measured against.

For the demonstrations of a split, the E_F that a controller would score if its fingertip force were exactly
F* delayed by d control steps, F*(t - d) (the first reference before that), against the demonstration's
contact force at t, as ``reforce eval`` measures it (mean over fingers and steps, then over episodes). F* is the
paper's post-hoc target, the mean of the next ``--horizon`` frames, so the best d sits near half the window.
No simulation: this is a property of the reference alone. For example
    PYTHONPATH=. .venv/bin/python scripts/reference_lead.py data/val_v3_3000 --split val --episodes 3000
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np
from tqdm import tqdm

from reforce_core.data.reference import future_mean_reference
from reforce_core.data.storage import DatasetReader
from reforce_core.evaluation.scenarios import DEFAULT_HORIZON_FRAMES


def delayed(values: np.ndarray, steps: int) -> np.ndarray:
    """``values`` [T, ...] shifted ``steps`` later, the first row repeated in front."""
    if steps == 0:
        return values
    return np.concatenate([np.repeat(values[:1], steps, axis=0), values[:-steps]])


def follower_errors(force_true: np.ndarray, force_reference: np.ndarray, max_delay: int) -> np.ndarray:
    """[max_delay + 1]: mean |F*(t - d) - F_true(t)| (N) over steps and fingers, for d = 0 .. max_delay."""
    return np.array([np.abs(delayed(force_reference, d) - force_true).mean() for d in range(max_delay + 1)])


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="reference_lead", description=__doc__.splitlines()[0])
    parser.add_argument("data", help="dataset folder")
    parser.add_argument("--split", default="test", help="split (default test)")
    parser.add_argument("--episodes", type=int, default=None, help="at most this many episodes (default all)")
    parser.add_argument("--horizon", type=int, default=DEFAULT_HORIZON_FRAMES,
                        help=f"future-window frames of F* (default {DEFAULT_HORIZON_FRAMES}, the evaluation's)")
    parser.add_argument("--max-delay", type=int, default=16, help="largest delay, control steps (default 16)")
    parser.add_argument("--json", help="write the curve here")
    args = parser.parse_args(argv)
    try:
        reader = DatasetReader(args.data)
        episodes = reader.episode_indices(args.split)
    except (OSError, ValueError) as err:
        parser.error(str(err))
    if args.episodes is not None:
        episodes = episodes[:args.episodes]
    if not episodes:
        parser.error(f"{args.data} has no episodes in split {args.split!r}")
    per_episode = []
    for index in tqdm(episodes, desc="episodes", unit="ep"):
        record = reader.read_episode(index)
        force_reference = future_mean_reference(np.asarray(record.force, dtype=float), args.horizon)
        per_episode.append(follower_errors(np.asarray(record.force_true, dtype=float), force_reference,
                                           args.max_delay))
    curve = np.mean(per_episode, axis=0)
    best = int(np.argmin(curve))
    print(f"{len(episodes)} episodes of {args.data} ({args.split}), F* = mean of the next {args.horizon} frames")
    print("delay (steps)  E_F of a follower of F*(t - delay) (N)")
    for d, value in enumerate(curve):
        print(f"{d:13d}  {value:.4f}{'  <- least' if d == best else ''}")
    if args.json:
        with open(args.json, "w") as out:
            json.dump({"data": args.data, "split": args.split, "episodes": len(episodes), "horizon": args.horizon,
                       "e_f_n_by_delay": curve.tolist(), "best_delay_steps": best}, out, indent=1)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
