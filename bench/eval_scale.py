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

Where the time goes, from the workers' CPU seconds of the same two runs
(``worker_cpu_s``; the 2N run minus the N run, per episode): preparing a chunk
(reading, scenarios, compiling the MuJoCo models, once for all controllers)
and each controller's rollouts. The baseline measured in the same run is the
bare physics of such scenes: mj_step on replayed commands, nothing else, in
this process, per control step, times the mean length of the episodes timed. ``vs_physics`` = a controller's CPU per episode / that floor;
``speed_vs_replay`` = replay's CPU per episode / the controller's.
``physics_floor_minutes`` is what the paper-scale run would take if it did
nothing but that physics on every worker (14,605 × controllers × floor /
workers), and ``ratio_to_physics_floor`` = paper_scale_minutes / that: how
much the rest of the evaluation costs, a figure that does not move with the
machine's speed the way the minutes do. Prints a table, then one JSON line
of figures.

    .venv/bin/python bench/eval_scale.py --data DIR [--episodes 128] [--workers 2] [--checkpoint PATH]
"""
from __future__ import annotations

import argparse
import json
import time

PAPER_EPISODES = 14_605
PHYSICS_EPISODES = 32


def physics_floor_ms(data: str, split: str, suite: str, episodes: int) -> float:
    """CPU ms per control step of bare physics: the scenes of the first ``episodes`` held-out episodes
    stepped on their reference commands (no controller, no recording)."""
    import mujoco

    from reforce_core.data.storage import DatasetReader
    from reforce_core.evaluation.evaluate import hand_spec_for, select_episodes, sim_config_of
    from reforce_core.evaluation.scenarios import build_scenario, suite_perturbation
    from reforce_core.sim.hand_sim import HandSim

    reader = DatasetReader(data)
    spec = hand_spec_for(reader)
    sim_config = sim_config_of(reader.meta)
    chosen, _ = select_episodes(reader, split, episodes, 0)
    scenarios = [build_scenario(reader.read_episode(i), suite_perturbation(suite, i, 0, spec.n_fingers),
                                sim_config, spec) for i in chosen]
    started = time.process_time()
    for sc in scenarios:
        sim = HandSim(spec, sc.obj, sc.placement, sc.sim_config, sensor_seed=sc.sensor_seed)
        sim.reset(sc.q_initial)
        for t in range(sc.n_steps):
            sim.data.ctrl[:spec.n_joints] = spec.clip(sc.q_ref[t])
            if t * sim.config.control_dt_s >= sc.hold_start_s:
                sim.set_object_supported(False)
            mujoco.mj_step(sim.model, sim.data, nstep=sim.config.substeps)
    return (time.process_time() - started) / sum(sc.n_steps for sc in scenarios) * 1e3


def main(argv=None) -> int:
    from reforce_core.controllers.registry import default_checkpoint_path
    from reforce_core.evaluation.evaluate import EvalConfig, evaluate

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--split", default="test")
    parser.add_argument("--episodes", type=int, default=128, help="N: the first timed run's episodes (then 2N)")
    parser.add_argument("--suite", default="default")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--backend", default="process")
    parser.add_argument("--chunk-size", type=int, default=32)
    parser.add_argument("--checkpoint", default=None, help="ReForce checkpoint (default models/reforce_default.pt)")
    parser.add_argument("--controllers", default="replay,admittance,reforce")
    args = parser.parse_args(argv)

    controllers = tuple(c for c in args.controllers.split(",") if c)
    checkpoint = args.checkpoint or str(default_checkpoint_path())

    def timed_run(episodes: int) -> tuple[float, int, dict]:
        config = EvalConfig(data=args.data, controllers=controllers, split=args.split, episodes=episodes,
                            suite=args.suite, workers=args.workers, backend=args.backend,
                            chunk_size=args.chunk_size, checkpoint=checkpoint if "reforce" in controllers else None)
        started = time.perf_counter()
        results = evaluate(config, progress=False)
        steps = sum(o["n_steps"] for o in results["outcomes"] if o["controller"] == controllers[0])
        return (time.perf_counter() - started, len(results["dataset"]["evaluated_episodes"]),
                {**results["worker_cpu_s"], "steps": steps})

    # One untimed chunk first warms the file cache (torch, MuJoCo, the shards), so that both timed
    # runs pay the same start-up.
    timed_run(args.chunk_size)
    (wall_n, n, cpu_n), (wall_2n, n2, cpu_2n) = timed_run(args.episodes), timed_run(2 * args.episodes)
    if n2 <= n:
        raise SystemExit(f"the {args.split} split has no more than {n} episodes; ask for fewer")
    rate = (n2 - n) / max(wall_2n - wall_n, 1e-9)
    startup = max(wall_n - n / rate, 0.0)
    minutes = (startup + PAPER_EPISODES / rate) / 60.0
    steps = cpu_2n.pop("steps") - cpu_n.pop("steps")   # control steps of the N episodes the 2N run adds
    cpu_ms = {part: (cpu_2n[part] - cpu_n[part]) / (n2 - n) * 1e3 for part in cpu_2n}
    # The floor per step, scaled to the added episodes' mean length.
    physics_ms = physics_floor_ms(args.data, args.split, args.suite, PHYSICS_EPISODES) * steps / (n2 - n)

    print(f"one evaluate() with {', '.join(controllers)}: {n} episodes in {wall_n:.2f} s, {n2} in {wall_2n:.2f} s "
          f"({args.workers} workers, chunks of {args.chunk_size})")
    print(f"steady rate {rate:.2f} episodes/s (each under every controller), start-up {startup:.2f} s")
    print(f"bare physics (same scenes, this process): {physics_ms:.1f} ms CPU per episode")
    print(f"{'part':<12} {'CPU ms/episode':>15} {'vs physics':>11} {'vs replay':>10}")
    replay_ms = cpu_ms.get("replay")
    for part, ms in cpu_ms.items():
        vs_replay = f"{replay_ms / ms:>10.2f}" if replay_ms and part != "prepare" else f"{'':>10}"
        print(f"{part:<12} {ms:>15.1f} {ms / physics_ms:>11.2f} {vs_replay}")
    floor_minutes = PAPER_EPISODES * len(controllers) * physics_ms / 1e3 / args.workers / 60.0
    print(f"paper scale ({PAPER_EPISODES} episodes x {len(controllers)} controllers, one command, "
          f"{args.workers} workers): {minutes:.1f} min; bare physics alone: {floor_minutes:.1f} min "
          f"(ratio {minutes / floor_minutes:.2f})")
    print(json.dumps({"bench": "eval_scale", "workers": args.workers, "backend": args.backend,
                      "chunk_size": args.chunk_size, "episodes": [n, n2], "suite": args.suite,
                      "controllers": list(controllers), "wall_s": [round(wall_n, 2), round(wall_2n, 2)],
                      "episodes_per_s": round(rate, 3), "startup_s": round(startup, 2),
                      "physics_ms_per_episode": round(physics_ms, 2),
                      "cpu_ms_per_episode": {k: round(v, 2) for k, v in cpu_ms.items()},
                      "vs_physics": {k: round(v / physics_ms, 3) for k, v in cpu_ms.items()},
                      "speed_vs_replay": {k: round(replay_ms / v, 3) for k, v in cpu_ms.items()
                                          if replay_ms and k != "prepare"},
                      "paper_episodes": PAPER_EPISODES, "paper_scale_minutes": round(minutes, 2),
                      "physics_floor_minutes": round(floor_minutes, 2),
                      "ratio_to_physics_floor": round(minutes / floor_minutes, 3)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
