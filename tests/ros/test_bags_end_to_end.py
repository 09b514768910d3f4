"""The whole data plane over real DDS: two recorded sessions of the live graph -> bag2dataset ->
train (tiny) -> a checkpoint that tracker_node loads and runs with."""
from __future__ import annotations

from ros_helpers import NodeProcess, Probe, Recorder, wait_until

from reforce_core.bags.dataset import BagDatasetConfig
from reforce_core.data.storage import DatasetReader
from reforce_core.hand import load_hand_spec
from reforce_core.tracker.config import TrainConfig
from reforce_core.tracker.train import train_tracker
from reforce_ros.bag_pipeline import bags_to_dataset
from reforce_ros.demo import default_bag

DOMAIN_SESSIONS = (156, 157)
DOMAIN_TRACKER = 158
# The sessions run next to other jobs on two cores, where the driver can stall for half a second: a
# 0.25 s bound on a stream's age, and a stall cuts the session into episodes (--on-gap split) instead
# of failing it (the default, 0.05 s and an error, suits a dedicated machine).
LOADED_MACHINE_MAX_AGE_S = 0.25


def record_session(domain: int, out, log_dir) -> None:
    """Record one live graph run (driver, reference player, replay controller) with recorder_node."""
    recorder = NodeProcess("recorder_node", domain, log_dir, {"out": str(out)})
    graph = None
    try:
        recorder.wait_for_log("recording")
        graph = NodeProcess("graph_runner", domain, log_dir, {},
                            args=["--controller", "replay", "--bag", str(default_bag()), "--start-delay", "2.0",
                                  "--min-subscribers", "2", "--until-bag-end", "0.5", "--duration", "120"])
        assert graph.proc.wait(timeout=180) == 0, graph.output()[-3000:]
        assert recorder.interrupt() == 0
    finally:
        if graph is not None:
            graph.kill()
        recorder.kill()
    assert "Traceback" not in recorder.stderr()


def test_recorded_sessions_train_a_model_that_tracker_node_runs(log_dir, tmp_path):
    spec = load_hand_spec()
    sessions = tmp_path / "sessions"
    sessions.mkdir()
    for k, domain in enumerate(DOMAIN_SESSIONS):
        record_session(domain, sessions / f"session_{k}", log_dir)

    ages = {role: LOADED_MACHINE_MAX_AGE_S for role in ("q_obs", "force", "q_cmd")}
    reader, report = bags_to_dataset(sorted(sessions.iterdir()), tmp_path / "data",
                                     BagDatasetConfig(max_age_s=ages, on_gap="split"))
    summary = reader.summary()
    assert summary["episodes"] >= 2 and summary["splits"]["train"]["episodes"] >= 1
    assert summary["splits"]["val"]["episodes"] >= 1
    for row in report.values():
        assert row["steps"] > 100 and row["topics"]["/xhand/joint_states"]["rate_hz"] > 50
    assert DatasetReader(tmp_path / "data").meta["source"] == "bags"

    result = train_tracker(reader, tmp_path / "run", TrainConfig(epochs=1, steps_per_epoch=5, batch_size=64),
                           progress=False)
    checkpoint = result.final_checkpoint

    probe = Probe(DOMAIN_TRACKER)
    recorder = Recorder(probe, spec)
    node = NodeProcess("tracker_node", DOMAIN_TRACKER, log_dir, {"checkpoint": str(checkpoint)})
    driver = NodeProcess("sim_driver_node", DOMAIN_TRACKER, log_dir, {"scene_file": str(default_bag())})
    player = NodeProcess("reference_player_node", DOMAIN_TRACKER, log_dir,
                         {"bag": str(default_bag()), "loop": True, "start_delay_s": 1.0})
    try:
        node.wait_for_log("controller at")
        wait_until(lambda: recorder.count("command") > 20, 90, "tracker_node commands from the bag-trained model")
        for process in (node, driver, player):
            assert process.interrupt() == 0
    finally:
        for process in (node, driver, player):
            process.kill()
        probe.close()
    assert f"checkpoint={checkpoint}" in node.output()      # the bag-trained model, not the shipped one
    assert "Traceback" not in node.stderr()
