"""Evaluation throughput: the projected time of a paper-scale evaluation, and where the time goes.

The paper-scale evaluation is one command, ``reforce eval --controllers
replay,admittance,reforce`` on 14,605 held-out episodes. This bench runs that
command's function, ``reforce_core.evaluation.evaluate``, with all the
controllers at once on the first N and then the first 2N held-out episodes
(same suite, seed, workers and chunk size) after an untimed warm-up chunk,
and times both runs. The difference gives the steady-state rate, so the fixed
cost of a run (starting the worker pool, importing torch, loading the
checkpoint) is counted once, not 14,605/N times:

    rate = N / (wall_2N − wall_N)   (episodes/s, each under every controller)
    start-up = wall_N − N / rate
    paper_scale_minutes = (start-up + 14,605 / rate) / 60

Where the time goes, from the workers' own accounts of the same two runs (the
2N run minus the N run, per episode): ``worker_cpu_s``, their CPU seconds for
preparing a chunk (reading, scenarios, compiling the MuJoCo models, once for
all controllers) and for each controller's rollouts, and
``worker_physics_s``, the part of each controller's seconds spent inside
``mj_step``. The physics is the baseline, measured in the same moments as
everything else, so the ratios hold however fast the shared machine is that
minute:

    vs_physics (per controller) = its CPU / its mj_step CPU
    ratio_to_physics_floor = all workers' CPU / all mj_step CPU
    physics_floor_minutes = paper_scale_minutes / ratio_to_physics_floor

(the time the paper-scale run would take doing nothing but its physics).
``speed_vs_replay`` = replay's CPU per episode / the controller's;
``controller_episodes_per_s`` = workers / (the controller's CPU per episode +
preparing one), the rate of a run of that controller alone. Prints a table,
then one JSON line of figures.

    .venv/bin/python bench/eval_scale.py --data DIR [--episodes 128] [--workers 2] [--checkpoint PATH]
"""
from __future__ import annotations

import argparse
import json
import time

PAPER_EPISODES = 14_605


def main(argv=None) -> int:
    from reforce_core.controllers.registry import default_checkpoint_path
    from reforce_core.evaluation.evaluate import EvalConfig, evaluate
    from reforce_core.parallel import add_parallel_arguments

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--split", default="test")
    parser.add_argument("--episodes", type=int, default=128, help="N: the first timed run's episodes (then 2N)")
    parser.add_argument("--suite", default="default")
    add_parallel_arguments(parser, default_workers=2)
    parser.add_argument("--chunk-size", type=int, default=32)
    parser.add_argument("--checkpoint", default=None, help="ReForce checkpoint (default models/reforce_default.pt)")
    parser.add_argument("--controllers", default="replay,admittance,reforce")
    args = parser.parse_args(argv)

    controllers = tuple(c for c in args.controllers.split(",") if c)
    checkpoint = args.checkpoint or str(default_checkpoint_path())

    def timed_run(episodes: int) -> tuple[float, int, dict, dict]:
        config = EvalConfig(data=args.data, controllers=controllers, split=args.split, episodes=episodes,
                            suite=args.suite, workers=args.workers, backend=args.backend,
                            ray_address=args.ray_address, chunk_size=args.chunk_size,
                            checkpoint=checkpoint if "reforce" in controllers else None)
        started = time.perf_counter()
        results = evaluate(config, progress=False)
        return (time.perf_counter() - started, len(results["dataset"]["evaluated_episodes"]),
                results["worker_cpu_s"], results["worker_physics_s"])

    # One untimed chunk first warms the file cache (torch, MuJoCo, the shards), so that both timed
    # runs pay the same start-up.
    timed_run(args.chunk_size)
    (wall_n, n, cpu_n, physics_n), (wall_2n, n2, cpu_2n, physics_2n) = \
        timed_run(args.episodes), timed_run(2 * args.episodes)
    if n2 <= n:
        raise SystemExit(f"the {args.split} split has no more than {n} episodes; ask for fewer")
    rate = (n2 - n) / max(wall_2n - wall_n, 1e-9)
    startup = max(wall_n - n / rate, 0.0)
    minutes = (startup + PAPER_EPISODES / rate) / 60.0
    cpu_ms = {part: (cpu_2n[part] - cpu_n[part]) / (n2 - n) * 1e3 for part in cpu_2n}
    physics_ms = {name: (physics_2n[name] - physics_n[name]) / (n2 - n) * 1e3 for name in physics_2n}
    ratio = sum(cpu_ms.values()) / sum(physics_ms.values())
    prepare_ms = cpu_ms.get("prepare", 0.0)
    alone_rate = {name: args.workers * 1e3 / (cpu_ms[name] + prepare_ms) for name in controllers}
    floor_minutes = minutes / ratio

    print(f"one evaluate() with {', '.join(controllers)}: {n} episodes in {wall_n:.2f} s, {n2} in {wall_2n:.2f} s "
          f"({args.workers} workers, chunks of {args.chunk_size})")
    print(f"steady rate {rate:.2f} episodes/s (each under every controller), start-up {startup:.2f} s")
    print(f"{'part':<12} {'CPU ms/episode':>15} {'mj_step ms':>11} {'vs physics':>11} {'vs replay':>10} "
          f"{'alone ep/s':>11}")
    replay_ms = cpu_ms.get("replay")
    for part, ms in cpu_ms.items():
        physics = physics_ms.get(part)
        physics_cols = f"{physics:>11.1f} {ms / physics:>11.2f}" if physics else f"{'':>11} {'':>11}"
        vs_replay = f"{replay_ms / ms:>10.2f}" if replay_ms and part != "prepare" else f"{'':>10}"
        alone = f"{alone_rate[part]:>11.1f}" if part in alone_rate else f"{'':>11}"
        print(f"{part:<12} {ms:>15.1f} {physics_cols} {vs_replay} {alone}")
    print(f"paper scale ({PAPER_EPISODES} episodes x {len(controllers)} controllers, one command, "
          f"{args.workers} workers): {minutes:.1f} min; its mj_step alone: {floor_minutes:.1f} min "
          f"(ratio {ratio:.2f})")
    print(json.dumps({"bench": "eval_scale", "workers": args.workers, "backend": args.backend,
                      "chunk_size": args.chunk_size, "episodes": [n, n2], "suite": args.suite,
                      "controllers": list(controllers), "wall_s": [round(wall_n, 2), round(wall_2n, 2)],
                      "episodes_per_s": round(rate, 3), "startup_s": round(startup, 2),
                      "cpu_ms_per_episode": {k: round(v, 2) for k, v in cpu_ms.items()},
                      "physics_ms_per_episode": {k: round(v, 2) for k, v in physics_ms.items()},
                      "vs_physics": {k: round(cpu_ms[k] / v, 3) for k, v in physics_ms.items()},
                      "speed_vs_replay": {k: round(replay_ms / v, 3) for k, v in cpu_ms.items()
                                          if replay_ms and k != "prepare"},
                      "controller_episodes_per_s": {k: round(v, 2) for k, v in alone_rate.items()},
                      "paper_episodes": PAPER_EPISODES, "paper_scale_minutes": round(minutes, 2),
                      "physics_floor_minutes": round(floor_minutes, 2),
                      "ratio_to_physics_floor": round(ratio, 3)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
