"""The ``reforce`` command line: one entry point, a subcommand per job.

Each area registers its own subcommands through ``register(subparsers)`` in
its ``cli`` module; this file only assembles them. The installed ``reforce``
script is ``reforce_ros.cli:main``, which adds the ROS-level subcommands
(make-bag, demo); ``python -m reforce_core.cli`` is the ROS-free subset.
"""
from __future__ import annotations

import argparse
import importlib
import sys

# Modules that contribute subcommands, in help order.
SUBCOMMAND_MODULES = (
    "reforce_core.hand.cli",
    "reforce_core.data.cli",
    "reforce_core.tracker.cli",
    "reforce_core.evaluation.cli",
    "reforce_core.human.cli",
)


class CommandError(Exception):
    """An error the user can fix: printed as one line, exit status 2."""


def build_parser(extra_modules: tuple[str, ...] = ()) -> argparse.ArgumentParser:
    """The parser of the core subcommands plus those of ``extra_modules`` (layers above may add theirs)."""
    parser = argparse.ArgumentParser(prog="reforce", description="ReForce: force-aware retargeting for dexterous hands.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for module_name in SUBCOMMAND_MODULES + tuple(extra_modules):
        importlib.import_module(module_name).register(sub)
    return parser


def main(argv: list[str] | None = None, extra_modules: tuple[str, ...] = ()) -> int:
    parser = build_parser(extra_modules)
    args = parser.parse_args(argv)
    try:
        result = args.func(args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except (CommandError, ValueError, FileNotFoundError) as err:
        print(f"reforce {args.command}: error: {err}", file=sys.stderr)
        return 2
    return int(result or 0)


if __name__ == "__main__":
    sys.exit(main())
