"""Ctrl-C (SIGINT) stops every node cleanly: exit status 0 and no traceback.

All nodes run together as one live graph (driver, player, tracker, admittance, and a
graph_runner with its own replay controller in another namespace), each with its parameter
YAML from config/ loaded through ``--ros-args --params-file``.
"""
from __future__ import annotations

from ros_helpers import REPO, NodeProcess, Probe, Recorder, wait_until

from reforce_core.hand import load_hand_spec
from reforce_core.paths import default_bag

DOMAIN = 106


def test_every_node_exits_cleanly_on_sigint(tracker_checkpoint, log_dir):
    config = REPO / "config"
    bag = str(default_bag())

    def params_file(name):
        return ["--params-file", str(config / f"{name}.yaml")]

    specs = [
        ("sim_driver_node", {"scene_file": bag}, [], params_file("sim_driver"), "simulating"),
        ("tracker_node", {"checkpoint": str(tracker_checkpoint)}, [], params_file("tracker"), "controller at"),
        ("admittance_node", {}, [], params_file("admittance"), "controller at"),
        ("reference_player_node", {"bag": bag, "loop": True, "start_delay_s": 0.0}, [],
         params_file("reference_player"), "loaded"),
        ("graph_runner", {}, ["--controller", "replay", "--bag", bag], ["-r", "__ns:=/other"], "controller at"),
    ]
    spec = load_hand_spec()
    probe = Probe(DOMAIN)
    recorder = Recorder(probe, spec)
    processes = []
    try:
        for module, params, args, ros_args, _ in specs:
            processes.append(NodeProcess(module, DOMAIN, log_dir, params, args=args, ros_args=ros_args))
        for process, (_, _, _, _, ready) in zip(processes, specs):
            process.wait_for_log(ready)
        wait_until(lambda: recorder.count("command") > 10 and recorder.count("reference") > 10, 60,
                   "a running graph")
        codes = {p.module: p.interrupt() for p in processes}
    finally:
        for p in processes:
            p.kill()
        probe.close()
    assert codes == {module: 0 for module, *_ in specs}, codes
    for p in processes:
        err = p.stderr()
        assert "Traceback" not in err, f"{p.module}:\n{err[-2000:]}"
        assert "tick stats" in err or p.module == "reference_player_node" or "published" in err
