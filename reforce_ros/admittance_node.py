"""admittance_node: the admittance baseline (``ControllerNode`` with the "admittance" controller).

Parameters (besides those of ``ControllerNode``): ``gains_file`` (admittance gains JSON;
default: models/admittance_gains.json when shipped, else the built-in gains).
Run: ``admittance_node --ros-args --params-file config/admittance.yaml``.
"""
from reforce_ros.controller_node import controller_main

main = controller_main("admittance")

if __name__ == "__main__":
    raise SystemExit(main())
