"""``reforce gen-data`` and ``reforce inspect-data``."""
from __future__ import annotations

import json
from pathlib import Path

from reforce_core.data.storage import META_FILE, DatasetError
from reforce_core.parallel import add_parallel_arguments


def load_config_file(path: Path | str) -> dict:
    """A generator config dict from a YAML (.yaml/.yml) or JSON file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise ValueError(f"cannot read generator config {path}: {err.strerror}") from None
    try:
        if path.suffix.lower() in (".yaml", ".yml"):
            import yaml

            data = yaml.safe_load(text)
        else:
            data = json.loads(text)
    except Exception as err:  # yaml.YAMLError or json.JSONDecodeError; both mean a malformed file
        raise ValueError(f"generator config {path} is not valid {path.suffix.lstrip('.') or 'JSON'}: "
                         f"{str(err).splitlines()[0]}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ValueError(f"generator config {path} must hold a mapping of field names to values")
    return data


def _gen_data(args) -> int:
    from reforce_core.data.generator import GeneratorConfig
    from reforce_core.data.runner import DEFAULT_SHARD_SIZE, generate_dataset
    from reforce_core.data.storage import read_meta

    out = Path(args.out)
    existing = read_meta(out) if (out / META_FILE).exists() else None
    if args.config is not None:
        config = GeneratorConfig.from_dict(load_config_file(args.config))
    elif existing is not None:
        config = GeneratorConfig.from_dict(existing["generator_config"])
    else:
        config = GeneratorConfig()
    seed = args.seed if args.seed is not None else (existing["base_seed"] if existing else 0)
    shard_size = args.shard_size if args.shard_size is not None else (
        existing["shard_size"] if existing else DEFAULT_SHARD_SIZE)
    report = generate_dataset(out, episodes=args.episodes, base_seed=seed, config=config, workers=args.workers,
                              backend=args.backend, ray_address=args.ray_address, shard_size=shard_size,
                              progress=not args.quiet)
    print(f"{out}: {report['episodes_planned']} episodes "
          f"({report['episodes_on_disk_before']} were on disk, {report['episodes_generated']} generated; "
          f"{report['shards_written']} shards written, {report['shards_skipped']} skipped) "
          f"in {report['wall_s']:.1f} s")
    return 0


def _inspect_data(args) -> int:
    from reforce_core.data.inspect import inspect_dataset

    summary = inspect_dataset(args.dir, png_path=args.png, n_plot=args.plot_episodes, split=args.split,
                              print_report=not args.json)
    if args.json:
        print(json.dumps(summary, indent=2))
    return 0


def register(sub) -> None:
    from reforce_core.data.runner import DEFAULT_SHARD_SIZE
    from reforce_core.data.splits import SPLITS

    p = sub.add_parser("gen-data", help="generate (or continue) a simulated grasp dataset",
                       description="Generate simulated XHand grasp episodes into HDF5 shards. Running again on "
                                   "the same --out continues it (complete shards are kept); a larger --episodes "
                                   "extends it. --seed, --shard-size and --config default to the values stored "
                                   "in an existing --out; different values are refused.")
    p.add_argument("--episodes", type=int, required=True, help="total number of episodes in the dataset")
    p.add_argument("--out", required=True, help="dataset folder")
    p.add_argument("--seed", type=int, default=None, help="base seed (default: 0, or the one stored in --out)")
    p.add_argument("--shard-size", type=int, default=None,
                   help=f"episodes per shard file (default: {DEFAULT_SHARD_SIZE}, or the one stored in --out)")
    p.add_argument("--config", default=None, help="generator config, YAML or JSON (fields of GeneratorConfig)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_parallel_arguments(p)
    p.set_defaults(func=_gen_data)

    p = sub.add_parser("inspect-data", help="statistics and plots of a dataset",
                       description="Episode and frame counts per split, failures, per-finger force statistics, "
                                   "contact coverage, and a PNG of a few episodes' forces and joints.")
    p.add_argument("dir", help="dataset folder")
    p.add_argument("--png", default=None, help="write a PNG of a few episodes' forces and joints here")
    p.add_argument("--plot-episodes", type=int, default=4, help="episodes to plot (default 4)")
    p.add_argument("--split", choices=SPLITS, default=None, help="only this split")
    p.add_argument("--json", action="store_true", help="print the summary as JSON instead of text")
    p.set_defaults(func=_inspect_data)


__all__ = ["register", "load_config_file", "DatasetError"]
