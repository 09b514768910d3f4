"""act_node over real DDS: the ACT reference server feeds tracker_node, which drives sim_driver_node.

A tiny ACT policy (trained here on synthetic demonstrations, seconds) is served for task
"paper_cup"; the tracker closes the loop against the simulation driver on the shipped scene on
simulation time. The reference arrives at the control rate, inside the joint limits, the
tracker's commands follow it, and the server reports its queries and missed deadlines at
shutdown.
"""
from __future__ import annotations

import time

import numpy as np
import pytest
from ros_helpers import NodeProcess, Probe, Recorder, wait_until

from reforce_core.act.config import ACTConfig, ACTTrainConfig
from reforce_core.act.dataset import Demonstration
from reforce_core.act.train import train_act
from reforce_core.hand import load_hand_spec
from reforce_core.paths import bags_dir
from reforce_msgs_py.topics import DEFAULT_TOPICS

TINY = ACTConfig(history_frames=9, chunk_length=32, context_widths=(16,), model_width=16, decoder_layers=1,
                 attention_heads=2, feedforward_width=32, dropout=0.0)

SCENE_BAG = "cylinder_offset"   # any shipped bag's scene.json: the world the driver simulates
DOMAIN_ACT = 151
DOMAIN_ACT_BAD = 152
DOMAIN_ACT_BAD_APPROACH = 153
DOMAIN_ACT_BAD_CLOSURE = 154


@pytest.fixture(scope="module")
def act_checkpoint(tmp_path_factory):
    spec = load_hand_spec()
    tau = np.linspace(0.0, 1.0, 200)[:, None]
    closure = np.sin(np.pi * tau) ** 2
    demos = [Demonstration(spec.clip(spec.lower + (spec.upper - spec.lower) * (0.2 + 0.4 * closure * (1 + 0.1 * i))),
                           np.repeat(closure * 0.5, spec.n_fingers, axis=1), 100.0, i) for i in range(3)]
    run = tmp_path_factory.mktemp("act_node_policy")
    return train_act(demos, "paper_cup", spec, run, ACTTrainConfig(policy=TINY, epochs=3), progress=False).checkpoint


def test_act_node_feeds_the_tracker_over_dds(act_checkpoint, tracker_checkpoint, tmp_path):
    spec = load_hand_spec()
    probe = Probe(DOMAIN_ACT, sim_time=True)
    recorder = Recorder(probe, spec)
    processes = []
    try:
        driver = NodeProcess("sim_driver_node", DOMAIN_ACT, tmp_path,
                             {"scene_file": str(bags_dir() / SCENE_BAG), "publish_clock": True})
        tracker = NodeProcess("tracker_node", DOMAIN_ACT, tmp_path,
                              {"checkpoint": str(tracker_checkpoint), "use_sim_time": True})
        act = NodeProcess("act_node", DOMAIN_ACT, tmp_path,
                          {"checkpoint": str(act_checkpoint), "task": "paper_cup", "use_sim_time": True})
        processes += [driver, tracker, act]
        act.wait_for_log("ACT reference server")
        act.wait_for_log("episode started")
        wait_until(lambda: recorder.count("reference") > 50, 90, "references from act_node")
        wait_until(lambda: recorder.count("command") > 50, 90, "commands from the tracker fed by act_node")
        # act_node is the only reference source in this graph: the tracker runs on what it serves.
        assert probe.node.count_publishers(DEFAULT_TOPICS.reference_joint_states) == 1
        assert probe.node.count_publishers(DEFAULT_TOPICS.reference_fingertip_force) == 1
        tracker.wait_for_log("control started")
        codes = {p.module: p.interrupt() for p in processes}
        assert set(codes.values()) == {0}, codes
        log = act.output()
    finally:
        for p in processes:
            p.kill()
        probe.close()
    _, q_ref = recorder.arrays("reference")
    _, f_ref = recorder.arrays("reference_force")
    assert np.all(q_ref >= spec.lower - 1e-6) and np.all(q_ref <= spec.upper + 1e-6)
    assert np.all(f_ref >= 0.0) and f_ref.shape[1] == spec.n_fingers
    # One reference per control period of simulated time, judged on the references' own stamps (the
    # probe's clock may still read 0 when the first ones arrive, under load): consecutive stamps one
    # period apart, except where the best-effort probe lost a few.
    stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for _, m in recorder.raw["reference"]])
    spacing = np.round(np.diff(stamps), 6)
    assert np.all(spacing > 0), "reference stamps go backwards or repeat"
    assert np.median(spacing) == pytest.approx(0.01), np.unique(spacing, return_counts=True)
    assert len(stamps) > 0.5 * 100 * (stamps[-1] - stamps[0]), (len(stamps), stamps[0], stamps[-1])
    _, q_cmd = recorder.arrays("command")
    assert np.all(q_cmd >= spec.lower - 1e-6) and np.all(q_cmd <= spec.upper + 1e-6)
    assert '"queries"' in log and "missed_deadlines" in log
    assert '"background_query": true' in log     # the default: the publish timer never waits for a query


@pytest.mark.parametrize("overrides, domain, message", [
    ({"task": "tongs"}, DOMAIN_ACT_BAD, "for task 'paper_cup', not for task 'tongs'"),
    ({"approach_rate_rad": -0.02}, DOMAIN_ACT_BAD_APPROACH,
     "approach limit closing_rate_rad must be a finite number >= 0"),
    ({"approach_rate_rad": 0.01, "approach_contact_closure_rad": [2.2, 2.2]}, DOMAIN_ACT_BAD_CLOSURE,
     "contact_closure_rad has 2 values; hand xhand_right needs one per finger (thumb, index, middle, ring, pinky"),
], ids=["checkpoint_for_another_task", "negative_approach_rate", "closures_not_one_per_finger"])
def test_act_node_refuses_bad_settings_naming_them(act_checkpoint, tmp_path, overrides, domain, message):
    act = NodeProcess("act_node", domain, tmp_path, {"checkpoint": str(act_checkpoint), **overrides})
    try:
        code = act.proc.wait(timeout=60)
    finally:
        act.kill()
    assert code != 0
    assert message in act.output()


DOMAIN_ACT_SAMPLES = 172


def test_act_node_ticks_on_samples_and_waits_for_the_command_answering_the_last_one(act_checkpoint, tmp_path):
    """``tick_on_sample``: one reference per joint-state sample, stamped with it. Once commands come, a sample
    waits for the command answering the sample before it (the history the in-process loop sees), then goes on;
    after ``sample_wait_s`` without one it is ticked with the newest command there is, and counted. A sample
    already ticked is not ticked again."""
    from sensor_msgs.msg import JointState

    from reforce_msgs_py.conversions import array_to_joint_state, ns_to_time
    from reforce_msgs_py.qos import command_publisher_qos, sensor_qos

    spec = load_hand_spec()
    probe = Probe(DOMAIN_ACT_SAMPLES)
    recorder = Recorder(probe, spec)
    pub_joints = probe.node.create_publisher(JointState, DEFAULT_TOPICS.xhand_joint_states, sensor_qos())
    pub_cmd = probe.node.create_publisher(JointState, DEFAULT_TOPICS.xhand_joint_command, command_publisher_qos())
    q = spec.clip(spec.lower + 0.3 * (spec.upper - spec.lower))
    act = NodeProcess("act_node", DOMAIN_ACT_SAMPLES, tmp_path,
                      {"checkpoint": str(act_checkpoint), "task": "paper_cup", "tick_on_sample": True,
                       "phase_from_first_command": True, "background_query": False, "sample_wait_s": 2.0})
    period_ns = 10_000_000

    def stamps():
        with probe.lock:
            return [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for _, m in recorder.raw["reference"]]

    def sample(ns):
        pub_joints.publish(array_to_joint_state(q, spec, stamp=ns_to_time(ns)))

    try:
        act.wait_for_log("one reference per joint-state sample")
        recorder.wait_matched("reference")
        # Until a reference comes back, DDS may still drop the first messages either way: warm up with samples
        # 10 ms apart (no command yet, so each is ticked at once) until one has its reference.
        ns = 1_000_000_000
        deadline = time.monotonic() + 60
        while not stamps() and time.monotonic() < deadline:
            ns += period_ns
            sample(ns)
            time.sleep(0.2)
        time.sleep(0.5)
        warm = stamps()
        assert warm and len(warm) == len(set(warm)), warm
        last = warm[-1]
        deadline = time.monotonic() + 60
        while "first command: phase clock restarted" not in act.output() and time.monotonic() < deadline:
            pub_cmd.publish(array_to_joint_state(q, spec, stamp=ns_to_time(last)))   # answers the last one
            time.sleep(0.2)
        a, b, c = ns + period_ns, ns + 2 * period_ns, ns + 3 * period_ns
        sample(a)
        wait_until(lambda: stamps()[-1] == a, 30, "sample a's reference (the last sample's command is in)")
        sample(a)                                            # a repeat: not ticked again
        sample(b)                                            # sample a not answered yet: b waits
        time.sleep(0.5)
        assert stamps()[len(warm):] == [a], "sample b must wait for the command answering sample a"
        pub_cmd.publish(array_to_joint_state(q, spec, stamp=ns_to_time(a)))
        wait_until(lambda: stamps()[-1] == b, 30, "sample b's reference once sample a's command came")
        sample(c)                                            # no command for b: c is ticked when the wait ends
        wait_until(lambda: stamps()[-1] == c, 30, "sample c's reference after the wait ran out")
        assert stamps()[len(warm):] == [a, b, c]
        assert act.interrupt() == 0
    finally:
        act.kill()
        probe.close()
    log = act.output()
    assert '"sample_waits": 2' in log and '"sample_wait_timeouts": 1' in log, log[-2000:]
    assert '"repeated_samples": 1' in log, log[-2000:]
