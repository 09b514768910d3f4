"""Evaluation throughput: episodes/s per controller, and the projected time of a paper-scale evaluation.

Runs ``reforce_core.evaluation.evaluate`` for each controller on the first N
and then the first 2N held-out episodes (same suite, seed, workers and chunk
size) and times both runs. The difference gives the steady-state rate, so the
fixed cost of a run (starting the worker pool, importing torch, loading the
checkpoint: a few seconds that a 48-episode run would otherwise spread over
its episodes) is counted once, not 14,605/N times:

    rate = N / (wall_2N − wall_N),   start-up = wall_N − N / rate
    paper_scale_minutes = Σ_controllers (start-up + 14,605 / rate) / 60

for the paper's held-out set of 14,605 episodes × the controllers measured.
``naive_paper_scale_minutes`` is the old projection from the N-episode run
alone. Ratios are against replay measured in the same run. Prints a table,
then one JSON line of figures.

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
    for name in controllers:
        def timed_run(episodes: int) -> tuple[float, int]:
            config = EvalConfig(data=args.data, controllers=(name,), split=args.split, episodes=episodes,
                                suite=args.suite, workers=args.workers, backend=args.backend,
                                chunk_size=args.chunk_size, checkpoint=checkpoint if name == "reforce" else None)
            started = time.perf_counter()
            results = evaluate(config, progress=False)
            return time.perf_counter() - started, len(results["dataset"]["evaluated_episodes"])

        # One untimed chunk first warms the file cache (torch, MuJoCo, the shards), so that both timed
        # runs pay the same start-up.
        timed_run(args.chunk_size)
        (wall_n, n), (wall_2n, n2) = timed_run(args.episodes), timed_run(2 * args.episodes)
        walls, counts = [wall_n, wall_2n], [n, n2]
        if counts[1] <= counts[0]:
            raise SystemExit(f"the {args.split} split has no more than {counts[0]} episodes; ask for fewer")
        rate = (counts[1] - counts[0]) / max(walls[1] - walls[0], 1e-9)
        figures[name] = {"episodes": counts[0], "wall_s": walls[0], "wall_2x_s": walls[1], "episodes_per_s": rate,
                         "startup_s": max(walls[0] - counts[0] / rate, 0.0),
                         "naive_episodes_per_s": counts[0] / walls[0]}
    base = figures.get("replay", {}).get("episodes_per_s")
    print(f"{'controller':<12} {'N':>5} {'wall N s':>9} {'wall 2N s':>10} {'episodes/s':>11} {'start-up s':>11} "
          f"{'vs replay':>9}")
    for name, f in figures.items():
        ratio = f["episodes_per_s"] / base if base else float("nan")
        f["speed_vs_replay"] = ratio
        print(f"{name:<12} {f['episodes']:>5} {f['wall_s']:>9.2f} {f['wall_2x_s']:>10.2f} {f['episodes_per_s']:>11.2f} "
              f"{f['startup_s']:>11.2f} {ratio:>9.2f}")
    minutes = sum((f["startup_s"] + PAPER_EPISODES / f["episodes_per_s"]) / 60.0 for f in figures.values())
    naive = sum(PAPER_EPISODES / f["naive_episodes_per_s"] / 60.0 for f in figures.values())
    print(f"paper scale ({PAPER_EPISODES} episodes x {len(figures)} controllers, {args.workers} workers): "
          f"{minutes:.1f} min (from the N-episode runs alone: {naive:.1f} min)")
    print(json.dumps({"bench": "eval_scale", "workers": args.workers, "backend": args.backend,
                      "chunk_size": args.chunk_size, "episodes": args.episodes, "suite": args.suite,
                      "episodes_per_s": {k: round(v["episodes_per_s"], 3) for k, v in figures.items()},
                      "startup_s": {k: round(v["startup_s"], 2) for k, v in figures.items()},
                      "speed_vs_replay": {k: round(v["speed_vs_replay"], 3) for k, v in figures.items()},
                      "paper_episodes": PAPER_EPISODES, "paper_scale_minutes": round(minutes, 2),
                      "naive_paper_scale_minutes": round(naive, 2)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
