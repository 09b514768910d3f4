"""bag2dataset conversion speed against a raw rosbags read + deserialise of the same bag, same run.

Figures (printed, never pass/fail on time):

* ``raw_rosbags_msgs_per_s``: ``rosbags`` Reader over every message of the bag's three robot topics,
  each deserialised with the Jazzy typestore (``deserialize_cdr``), nothing else.
* ``bag2dataset_msgs_per_s``: the bag's messages divided by the wall time of ``bags_to_dataset``
  on it (read, validate by joint name, align onto the 100 Hz clock, write the HDF5 dataset).
* ``ratio_to_raw_rosbags_read`` = conversion / raw (goal >= 0.8).
* ``peak_rss_mb`` of the conversion for a bag of ``--minutes`` and one of 10x as long (flat memory:
  ``rss_ratio_long_to_short`` near 1 is the goal; the arrays of a 10-min bag are a few MB).

The bag: a generated episode's q, F, q_cmd repeated end to end at 100 Hz (3 messages per step),
mcap. Usage: ``python bench/bag2dataset.py [--minutes 1] [--repeats 3]``; the last line is JSON.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from rosbags.rosbag2 import Reader  # noqa: E402

from reforce_core.data.generator import GeneratorConfig, generate_episode  # noqa: E402
from reforce_core.hand import load_hand_spec  # noqa: E402
from reforce_msgs_py.bags import TYPESTORE, write_robot_bag  # noqa: E402
from reforce_ros.bag_pipeline import bags_to_dataset  # noqa: E402

START_NS = 1_765_886_400_000_000_000


def make_bag(path: Path, minutes: float, spec) -> int:
    """A robot bag of ``minutes`` at 100 Hz; returns its message count."""
    record = generate_episode(GeneratorConfig(), 45, 0, spec)
    steps = int(minutes * 60 * record.control_rate_hz)
    repeat = -(-steps // record.n_steps)
    q_obs, q_cmd, force = (np.tile(a, (repeat, 1))[:steps] for a in (record.q_obs, record.q_cmd, record.force))
    write_robot_bag(path, np.arange(steps) / record.control_rate_hz, q_obs, q_cmd, force, spec, start_ns=START_NS)
    return 3 * steps


def raw_read(path: Path) -> int:
    count = 0
    with Reader(path) as reader:
        for connection, _, raw in reader.messages():
            TYPESTORE.deserialize_cdr(raw, connection.msgtype)
            count += 1
    return count


def peak_rss_of_conversion(bag: Path, out: Path) -> float:
    """Peak RSS (MB) of a fresh process converting ``bag`` (ru_maxrss of the child)."""
    code = ("import resource, sys; sys.path.insert(0, %r); from reforce_ros.bag_pipeline import bags_to_dataset; "
            "bags_to_dataset([%r], %r); print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)"
            % (str(Path(__file__).resolve().parent.parent), str(bag), str(out)))
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                            env=dict(os.environ, OMP_NUM_THREADS="1"))
    return float(result.stdout.strip().splitlines()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, default=1.0, help="length of the timed bag (default 1 min)")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs of each, best kept (default 3)")
    parser.add_argument("--no-memory", action="store_true", help="skip the 1x / 10x peak-memory comparison")
    args = parser.parse_args()
    spec = load_hand_spec()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        messages = make_bag(tmp / "bag", args.minutes, spec)
        raw_s, conv_s = [], []
        for k in range(args.repeats):
            started = time.perf_counter()
            assert raw_read(tmp / "bag") == messages
            raw_s.append(time.perf_counter() - started)
            started = time.perf_counter()
            bags_to_dataset([tmp / "bag"], tmp / "data")
            conv_s.append(time.perf_counter() - started)
        raw_rate, conv_rate = messages / min(raw_s), messages / min(conv_s)
        print(f"bag: {messages} messages ({args.minutes:g} min of q, F, q_cmd at 100 Hz, mcap)")
        print(f"raw rosbags read + deserialise: {raw_rate:,.0f} msg/s (best of {args.repeats})")
        print(f"bag2dataset conversion:        {conv_rate:,.0f} msg/s (best of {args.repeats})")
        print(f"ratio_to_raw_rosbags_read = {conv_rate / raw_rate:.3f} (goal >= 0.8)")
        figures = {"bench": "bag2dataset", "messages": messages, "minutes": args.minutes,
                   "raw_rosbags_msgs_per_s": raw_rate, "bag2dataset_msgs_per_s": conv_rate,
                   "ratio_to_raw_rosbags_read": conv_rate / raw_rate}
        if not args.no_memory:
            make_bag(tmp / "long", 10 * args.minutes, spec)
            short = peak_rss_of_conversion(tmp / "bag", tmp / "d1")
            long = peak_rss_of_conversion(tmp / "long", tmp / "d2")
            print(f"peak RSS of a conversion: {short:.0f} MB ({args.minutes:g} min), {long:.0f} MB "
                  f"({10 * args.minutes:g} min): ratio {long / short:.2f}")
            figures.update(peak_rss_mb_short=short, peak_rss_mb_long=long, rss_ratio_long_to_short=long / short)
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
