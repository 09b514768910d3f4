"""tracker_node: ReForce closed-loop force tracking (``ControllerNode`` with the "reforce" controller).

Parameters (besides those of ``ControllerNode``): ``checkpoint`` (default: the shipped
models/reforce_default.pt). Run: ``tracker_node --ros-args --params-file config/tracker.yaml``.
"""
from reforce_ros.controller_node import controller_main

main = controller_main("reforce")

if __name__ == "__main__":
    raise SystemExit(main())
