"""Where two controllers' held-object counts differ (``reforce_core.evaluation.held_split``).

Reads a ``reforce eval --json`` result (.json or .json.gz) and prints, for the episodes one controller held and the
other dropped, how many of each side's drops slipped just past the 20 mm limit (under 30 mm) and how many were clear
drops (100 mm or more); with ``--data`` (the evaluated dataset) also how many of them are episodes whose
demonstration dropped its object too. Run it on validation results, e.g.
    PYTHONPATH=. .venv/bin/python scripts/held_discordance.py runs/val3000.json --data data/val_v3_3000
"""
from __future__ import annotations

import argparse
import json
import sys

from tqdm import tqdm

from reforce_core.data.storage import DatasetReader
from reforce_core.evaluation.held_split import CLEAR_DROP_FACTOR, NEAR_LIMIT_FACTOR, held_split
from reforce_core.evaluation.quality_goal import load_result


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="held_discordance", description=__doc__.splitlines()[0])
    parser.add_argument("results", help="reforce eval --json output (.json or .json.gz)")
    parser.add_argument("--first", default="admittance", help="controller (default admittance)")
    parser.add_argument("--second", default="reforce", help="controller (default reforce)")
    parser.add_argument("--data", help="the evaluated dataset, for the demonstrations' own hold results")
    parser.add_argument("--json", help="write the split here")
    args = parser.parse_args(argv)
    result = load_result(args.results)
    if "outcomes" not in result:
        parser.error(f"{args.results} has no per-episode outcomes (write it with reforce eval --json)")
    try:
        split = held_split(result["outcomes"], args.first, args.second)
    except ValueError as err:
        parser.error(str(err))
    if args.data:   # the demonstrations of the discordant episodes only: a few hundred of a paper-scale set
        reader = DatasetReader(args.data)
        episodes = sorted(e for row in split.values() for e in row.episodes)
        demonstration_held = {i: bool((reader.read_episode(i).params.get("hold_result") or {}).get("held", False))
                              for i in tqdm(episodes, desc="demonstrations", unit="episode")}
        split = held_split(result["outcomes"], args.first, args.second, demonstration_held)
    print(f"episodes one of {args.first} and {args.second} held and the other dropped: "
          f"{sum(s.dropped for s in split.values())}")
    for name, row in split.items():
        demo = "" if row.demonstration_dropped is None else f", {row.demonstration_dropped} whose demonstration dropped"
        print(f"{name} dropped {row.dropped}: {row.near_limit} slipped under {NEAR_LIMIT_FACTOR:g} x the limit, "
              f"{row.clear} {CLEAR_DROP_FACTOR:g} x or more{demo}")
    if args.json:
        with open(args.json, "w") as out:
            json.dump({"results": args.results, "split": {k: v.to_dict() for k, v in split.items()}}, out, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
