"""admittance_node: the admittance baseline (``ControllerNode`` with the "admittance" controller).

Parameters (besides those of ``ControllerNode``): ``gains_file`` (admittance gains JSON;
default: models/admittance_gains.json when shipped, else the built-in gains).
Run: ``admittance_node --ros-args --params-file config/admittance.yaml``.
"""
from __future__ import annotations

from reforce_ros.common import main_guard, run_nodes
from reforce_ros.controller_node import ControllerNode

CONTROLLER = "admittance"


def make_node(**kwargs) -> ControllerNode:
    return ControllerNode(CONTROLLER, **kwargs)


@main_guard
def main(args: list[str] | None = None) -> int:
    """Run the admittance controller node until Ctrl-C."""
    return run_nodes(lambda: [make_node()], args)


if __name__ == "__main__":
    raise SystemExit(main())
