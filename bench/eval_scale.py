"""Evaluation throughput: episodes/s per controller, and the projected time of a paper-scale evaluation.

Runs ``reforce_core.evaluation.evaluate`` on the same N held-out episodes for
each controller (same suite, seed, workers and chunk size), times each run
(wall clock, including pool start-up), and projects

    paper_scale_minutes = Σ_controllers 14,605 / (episodes/s) / 60

for the paper's held-out set of 14,605 episodes × the controllers measured.
Ratios are against replay measured in the same run. Prints a table, then
one JSON line of figures.

    .venv/bin/python bench/eval_scale.py --data DIR [--episodes 16] [--workers 2] [--checkpoint PATH]
"""
from __future__ import annotations

import argparse
import json
import time

PAPER_EPISODES = 14_605


def main(argv=None) -> int:
    from reforce_core.controllers.registry import default_checkpoint_path
    from reforce_core.evaluation.evaluate import EvalConfig, evaluate

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--split", default="test")
    parser.add_argument("--episodes", type=int, default=16)
    parser.add_argument("--suite", default="default")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--backend", default="process")
    parser.add_argument("--chunk-size", type=int, default=8)
    parser.add_argument("--checkpoint", default=None, help="ReForce checkpoint (default models/reforce_default.pt)")
    parser.add_argument("--controllers", default="replay,admittance,reforce")
    args = parser.parse_args(argv)

    controllers = [c for c in args.controllers.split(",") if c]
    checkpoint = args.checkpoint or str(default_checkpoint_path())
    figures = {}
    steps = None
    for name in controllers:
        config = EvalConfig(data=args.data, controllers=(name,), split=args.split, episodes=args.episodes,
                            suite=args.suite, workers=args.workers, backend=args.backend,
                            chunk_size=args.chunk_size, checkpoint=checkpoint if name == "reforce" else None)
        started = time.perf_counter()
        results = evaluate(config, progress=False)
        wall = time.perf_counter() - started
        n = len(results["dataset"]["evaluated_episodes"])
        steps = sum(o["n_steps"] for o in results["outcomes"])
        figures[name] = {"episodes": n, "wall_s": wall, "episodes_per_s": n / wall, "control_steps_per_s": steps / wall,
                         "e_f_n": results["controllers"][name]["e_f_n"]}
    base = figures.get("replay", {}).get("episodes_per_s")
    print(f"{'controller':<12} {'episodes':>8} {'wall s':>8} {'episodes/s':>11} {'steps/s':>9} {'vs replay':>9}")
    for name, f in figures.items():
        ratio = f["episodes_per_s"] / base if base else float("nan")
        f["speed_vs_replay"] = ratio
        print(f"{name:<12} {f['episodes']:>8} {f['wall_s']:>8.2f} {f['episodes_per_s']:>11.2f} "
              f"{f['control_steps_per_s']:>9.0f} {ratio:>9.2f}")
    minutes = sum(PAPER_EPISODES / f["episodes_per_s"] / 60.0 for f in figures.values())
    print(f"paper scale ({PAPER_EPISODES} episodes x {len(figures)} controllers, {args.workers} workers): "
          f"{minutes:.1f} min")
    print(json.dumps({"bench": "eval_scale", "workers": args.workers, "backend": args.backend,
                      "chunk_size": args.chunk_size, "episodes": args.episodes, "suite": args.suite,
                      "episodes_per_s": {k: round(v["episodes_per_s"], 3) for k, v in figures.items()},
                      "speed_vs_replay": {k: round(v["speed_vs_replay"], 3) for k, v in figures.items()},
                      "paper_episodes": PAPER_EPISODES, "paper_scale_minutes": round(minutes, 2)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
