"""``reforce translate-live`` on the shipped human bag: the offline translation (glove skeleton + FSR counts
retargeted, then executed closed loop in MuJoCo) against the same reference played live through the ROS graph
(reference_player_node -> controller node -> sim_driver_node over Fast DDS, on simulation time) and recorded by
recorder_node.

In lockstep (the default) the graph's timing is the offline run's own and repeats run to run (measured, live /
offline: ReForce 0.303505 / 0.303505 N, admittance 0.359213 / 0.359214, the difference being the Float32 force
messages; replay 0.4241 / 0.4198). Without lockstep the driver steps on its timer and a command lands zero, one or
two periods late with DDS timing: the live figure then lies among the offline ones for those latencies.
"""
from __future__ import annotations

import json

import pytest

from reforce_msgs_py.bags import bag_topics, iter_bag_messages
from reforce_msgs_py.topics import DEFAULT_TOPICS
from reforce_ros.bag_pipeline import translate_bag
from reforce_ros.cli import main
from reforce_ros.demo import default_human_bag
from reforce_ros.translate_live import LIVE_FILE, LIVE_TOPICS, translate_live

DOMAINS = {"replay": 214, "reforce": 215, "admittance": 217, "timer": 214}
SLOW_GRAPH = 0.5         # half real time: a loaded 2-core machine keeps its 100 Hz periods
# The closed-loop controllers run the offline rollout's commands in the graph: each driver sample waits for the
# reference of its own instant (reference_wait_s), and the live and offline E_F then differ only by the rounding
# of forces to Float32 on the wire (1e-7 N; two of three runs at load 2.8). One race is left at the start: when
# the first command takes longer than a driver period to arrive, the driver has published one more held sample,
# which the controller answers as if it were the state after the first command (measured once: 0.016 N). Until
# session 12 the graph differed by 0.02-0.04 N every run: it started one period late, answered every sample with
# the next period's reference, and ReForce's envelope let its command follow a jumping q* further than the live
# loop's 0.088 rad step guard allowed.
LOCKSTEP_TOLERANCE_N = 0.03
# Replay plays the retargeted q* as it is offline, while the live loop's command-step guard (0.088 rad per
# period) cuts its jumps (up to 0.47 rad per step on this bag): 0.004 N.
REPLAY_LOCKSTEP_TOLERANCE_N = 0.01
BAND_MARGIN_N = 0.03     # around the offline figures for command latencies of 0-2 periods


def test_replay_live_matches_the_offline_translation(tmp_path, capsys):
    bag = default_human_bag()
    out = tmp_path / "replay"
    assert main(["translate-live", str(bag), "--out", str(out), "--controller", "replay", "--domain-id",
                 str(DOMAINS["replay"]), "--real-time-factor", str(SLOW_GRAPH)]) == 0
    assert "E_F live" in capsys.readouterr().out
    result = json.loads((out / LIVE_FILE).read_text())
    assert result["lockstep"] and abs(result["difference_n"]) < REPLAY_LOCKSTEP_TOLERANCE_N, result
    # The live bag is a recorder_node bag of the graph: every topic, the whole reference, real commands.
    assert set(bag_topics(out / "live")) == set(LIVE_TOPICS)
    assert result["live_messages"]["reference"] == result["steps"]
    assert result["live_messages"]["command"] >= result["steps"]
    for message in iter_bag_messages(out / "live", DEFAULT_TOPICS.reference_joint_states):
        stamp = message.msg.header.stamp   # the player's stamps: simulation time, as the recorder's log times
        assert abs(stamp.sec * 10**9 + stamp.nanosec - message.timestamp_ns) < 50_000_000
    # The offline half is `reforce translate` of the human bag with the graph's timing.
    offline = json.loads((out / "offline" / "translation.json").read_text())
    assert offline["source"]["kind"] == "human" and offline["command_delay_steps"] == 0
    assert offline["metrics"]["e_f"] == result["e_f_offline_n"]
    # A second run replaces its own folder; a foreign folder is refused.
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "keep.txt").write_text("x")
    with pytest.raises(FileExistsError):
        translate_live(bag, foreign, "replay", domain_id=DOMAINS["replay"])


@pytest.mark.parametrize("controller", ["reforce", "admittance"])
def test_closed_loop_live_in_lockstep_matches_the_offline_translation(tmp_path, tracker_checkpoint, controller):
    checkpoint = {"checkpoint": str(tracker_checkpoint)} if controller == "reforce" else {}
    result = translate_live(default_human_bag(), tmp_path / controller, controller, domain_id=DOMAINS[controller],
                            real_time_factor=SLOW_GRAPH, **checkpoint)
    assert result["lockstep"] and abs(result["difference_n"]) < LOCKSTEP_TOLERANCE_N, result


def test_reforce_live_on_the_timer_lies_within_the_offline_figures_for_dds_latencies(tmp_path, tracker_checkpoint):
    bag = default_human_bag()
    result = translate_live(bag, tmp_path / "reforce", "reforce", domain_id=DOMAINS["timer"],
                            checkpoint=str(tracker_checkpoint), real_time_factor=SLOW_GRAPH, lockstep=False)
    offline = [translate_bag(bag, tmp_path / f"delay{d}", "reforce", checkpoint=str(tracker_checkpoint),
                             metric_force="measured", command_delay_steps=d)["metrics"]["e_f"] for d in (0, 1, 2)]
    assert not result["lockstep"] and offline[1] == pytest.approx(result["e_f_offline_n"])
    low, high = min(offline) - BAND_MARGIN_N, max(offline) + BAND_MARGIN_N
    assert low <= result["e_f_live_n"] <= high, (result["e_f_live_n"], offline)
