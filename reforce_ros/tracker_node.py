"""tracker_node: ReForce closed-loop force tracking (``ControllerNode`` with the "reforce" controller).

Parameters (besides those of ``ControllerNode``): ``checkpoint`` (default: the shipped
models/reforce_default.pt). Run: ``tracker_node --ros-args --params-file config/tracker.yaml``.
"""
from __future__ import annotations

from reforce_ros.common import main_guard, run_nodes
from reforce_ros.controller_node import ControllerNode

CONTROLLER = "reforce"


def make_node(**kwargs) -> ControllerNode:
    return ControllerNode(CONTROLLER, **kwargs)


@main_guard
def main(args: list[str] | None = None) -> int:
    """Run the ReForce tracker node until Ctrl-C."""
    return run_nodes(lambda: [make_node()], args)


if __name__ == "__main__":
    raise SystemExit(main())
