"""Offline translation speed: simulated seconds per wall second on one core, and peak memory vs bag length.

Figures (printed, never pass/fail on time):

* ``realtime_factor``: ReForce translating a reference bag of ``--minutes``: simulated s per second of
  one core (the process's CPU time of ``translate_bag``, one thread: read the bag, roll out closed loop
  in MuJoCo, write the robot bag; goal >= 20). CPU time is what a dedicated core's wall time would be;
  ``realtime_factor_wall`` (simulated s / wall s) is printed too and is lower on a shared machine.
* the same for replay (the baseline of this run: physics and I/O with a free controller) and
  admittance, and ReForce's factor as a ratio to replay's;
* ``peak_rss_mb`` of a ReForce translation of the bag and of one 10x as long (flat memory:
  ``rss_ratio_long_to_short`` near 1).

Each translation runs in its own process with one thread (OMP_NUM_THREADS=1, torch 1 thread) so the
figures are per core. The bag: the shipped ``cylinder_offset`` reference (the grasp and lift), its last
sample held to the bag's length, with the shipped scene. Usage: ``python bench/translate.py
[--minutes 1]``; the last line is JSON.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from reforce_core.hand import load_hand_spec  # noqa: E402
from reforce_core.paths import bags_dir  # noqa: E402
from reforce_core.sim.scene_file import SCENE_FILE  # noqa: E402
from reforce_msgs_py.bags import read_reference_bag, write_reference_bag  # noqa: E402

CHILD = """
import json, resource, sys, time
sys.path.insert(0, {root!r})
import torch
torch.set_num_threads(1)
from reforce_ros.bag_pipeline import translate_bag
started, cpu = time.perf_counter(), time.process_time()
result = translate_bag({bag!r}, {out!r}, {controller!r})
wall, cpu = time.perf_counter() - started, time.process_time() - cpu
print(json.dumps({{"wall_s": wall, "cpu_s": cpu, "simulated_s": result["simulated_s"], "steps": result["steps"],
                   "physics_s": result["physics_s"], "e_f": result["metrics"]["e_f"],
                   "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}}))
"""


def long_reference_bag(path: Path, minutes: float, spec) -> Path:
    """The shipped reference with its last sample held to ``minutes``, scene.json beside it."""
    source = bags_dir() / "cylinder_offset"
    track = read_reference_bag(source, spec)
    rate = 1.0 / float(np.median(np.diff(track.times_s)))
    steps = max(len(track.times_s), int(minutes * 60 * rate))
    hold = np.minimum(np.arange(steps), len(track.times_s) - 1)
    write_reference_bag(path, np.arange(steps) / rate, track.q_ref[hold], track.force_ref[hold], spec,
                        start_ns=track.start_ns)
    shutil.copyfile(source / SCENE_FILE, path / SCENE_FILE)
    return path


def run(bag: Path, out: Path, controller: str) -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    code = CHILD.format(root=str(ROOT), bag=str(bag), out=str(out), controller=controller)
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    if result.returncode != 0:
        raise RuntimeError(f"translation with {controller} failed:\n{result.stderr[-2000:]}")
    return json.loads(result.stdout.strip().splitlines()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, default=1.0, help="length of the timed bag (default 1 min)")
    parser.add_argument("--no-memory", action="store_true", help="skip the 10x-longer bag")
    args = parser.parse_args()
    spec = load_hand_spec()
    figures = {"bench": "translate", "minutes": args.minutes}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        bag = long_reference_bag(tmp / "short", args.minutes, spec)
        rows = {name: run(bag, tmp / f"out_{name}", name) for name in ("replay", "admittance", "reforce")}
        for name, row in rows.items():
            row["realtime_factor"] = row["simulated_s"] / row["cpu_s"]
            print(f"{name:<11s} {row['simulated_s']:7.1f} simulated s in {row['cpu_s']:6.2f} CPU s "
                  f"({row['wall_s']:6.2f} wall s): {row['realtime_factor']:6.1f}x real time per core "
                  f"(wall: {row['simulated_s'] / row['wall_s']:.1f}x; mj_step {row['physics_s']:.2f} s, "
                  f"peak RSS {row['peak_rss_mb']:.0f} MB)")
        factor = rows["reforce"]["realtime_factor"]
        print(f"realtime_factor (reforce) = {factor:.1f} (goal >= 20); "
              f"{factor / rows['replay']['realtime_factor']:.2f} of replay's")
        figures.update(realtime_factor=factor,
                       realtime_factor_wall=rows["reforce"]["simulated_s"] / rows["reforce"]["wall_s"],
                       realtime_factor_replay=rows["replay"]["realtime_factor"],
                       realtime_factor_admittance=rows["admittance"]["realtime_factor"],
                       ratio_to_replay=factor / rows["replay"]["realtime_factor"],
                       peak_rss_mb_short=rows["reforce"]["peak_rss_mb"])
        if not args.no_memory:
            long_bag = long_reference_bag(tmp / "long", 10 * args.minutes, spec)
            long_row = run(long_bag, tmp / "out_long", "reforce")
            ratio = long_row["peak_rss_mb"] / rows["reforce"]["peak_rss_mb"]
            print(f"peak RSS, reforce: {rows['reforce']['peak_rss_mb']:.0f} MB ({args.minutes:g} min), "
                  f"{long_row['peak_rss_mb']:.0f} MB ({10 * args.minutes:g} min): ratio {ratio:.2f}; "
                  f"{long_row['simulated_s'] / long_row['cpu_s']:.1f}x real time per core on the long bag")
            figures.update(peak_rss_mb_long=long_row["peak_rss_mb"], rss_ratio_long_to_short=ratio,
                           realtime_factor_long=long_row["simulated_s"] / long_row["cpu_s"])
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
