"""`colcon build` lays the package out the way `ros2 run reforce_ros <node>` finds it.

Build with the installed colcon into a temporary build/install base, then with
AMENT_PREFIX_PATH pointing at the install prefix, ament_index_python finds the package and
every node executable exists at <prefix>/lib/reforce_ros/<node> and is executable; the
shipped bags, configs and launch file sit under share/reforce_ros.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGE = "reforce_ros"
NODES = ("sim_driver_node", "tracker_node", "admittance_node", "reference_player_node", "graph_runner",
         "glove_node", "fsr_node")


def test_colcon_install_layout(tmp_path):
    colcon = Path(sys.executable).parent / "colcon"
    build = subprocess.run(
        [str(colcon), "--log-base", str(tmp_path / "log"), "build", "--base-paths", str(REPO),
         "--build-base", str(tmp_path / "build"), "--install-base", str(tmp_path / "install")],
        cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    install = tmp_path / "install"
    # colcon's default (isolated) layout puts the package under install/<pkg>; merged puts it at install/.
    prefixes = [p for p in (install / PACKAGE, install) if (p / "share" / PACKAGE / "package.xml").exists()]
    assert prefixes, f"no share/{PACKAGE}/package.xml under {install}"
    env = dict(os.environ, AMENT_PREFIX_PATH=str(prefixes[0]))
    found = subprocess.run(
        [sys.executable, "-c", f"from ament_index_python.packages import get_package_prefix; "
                               f"print(get_package_prefix({PACKAGE!r}))"],
        env=env, capture_output=True, text=True, timeout=60)
    assert found.returncode == 0, found.stderr
    prefix = Path(found.stdout.strip())
    assert prefix.resolve() == prefixes[0].resolve()
    for node in NODES:
        exe = prefix / "lib" / PACKAGE / node
        assert exe.is_file(), f"{exe} missing: `ros2 run {PACKAGE} {node}` would say 'No executable found'"
        assert os.access(exe, os.X_OK), f"{exe} is not executable"
    share = prefix / "share" / PACKAGE
    assert (share / "launch" / "reforce_graph.launch.py").is_file()
    for name in ("sim_driver", "tracker", "admittance", "reference_player", "glove", "fsr"):
        assert (share / "config" / f"{name}.yaml").is_file()
    assert (share / "config" / "datasets" / "heldout_test.yaml").is_file()
    assert (share / "config" / "retarget" / "xhand_right.yaml").is_file()
    for bag in (REPO / "bags").iterdir():
        if bag.is_dir():
            for item in bag.iterdir():
                assert (share / "bags" / bag.name / item.name).is_file(), f"bag file {item} not installed"
    # The installed entry point runs (imports resolve) from the install tree.
    site = next(prefix.glob("lib/python3*/site-packages"))
    runner = subprocess.run([str(prefix / "lib" / PACKAGE / "graph_runner"), "--help"],
                            env=dict(env, PYTHONPATH=str(site)), capture_output=True, text=True, timeout=120)
    assert runner.returncode == 0 and "--controller" in runner.stdout, runner.stderr[-2000:]
