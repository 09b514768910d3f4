"""The installed ``reforce`` command: the core subcommands plus the ROS-level ones (make-bag, demo, record, bag2dataset, translate)."""
from __future__ import annotations

import sys

from reforce_core.cli import main as core_main

ROS_SUBCOMMAND_MODULES = ("reforce_ros.demo", "reforce_ros.human_bag_cli", "reforce_ros.bag_commands",
                         "reforce_ros.act_demos_cli", "reforce_ros.learned_cli")


def main(argv: list[str] | None = None) -> int:
    return core_main(argv, extra_modules=ROS_SUBCOMMAND_MODULES)


if __name__ == "__main__":
    sys.exit(main())
