"""human_bag_player_node over DDS: the skeleton on /manus/skeleton at the glove rate, and the FSR counts
as protocol lines that pyserial reads from the pty's device path (a real serial device)."""
from __future__ import annotations

import time

import numpy as np
import serial
from geometry_msgs.msg import PoseArray
from ros_helpers import NodeProcess, Probe, wait_until
from std_srvs.srv import Trigger

from reforce_core.hand import load_hand_spec
from reforce_core.human.fsr_protocol import FsrSample, FsrStreamDecoder
from reforce_msgs_py.human import pose_array_to_skeleton
from reforce_msgs_py.human_bags import read_human_bag
from reforce_msgs_py.qos import recording_qos
from reforce_msgs_py.topics import DEFAULT_TOPICS
from reforce_ros.human_bag_player_node import default_human_bag

DOMAIN = 141


def test_player_publishes_the_skeleton_and_writes_the_fsr_lines_to_a_pty(log_dir):
    spec = load_hand_spec()
    bag = read_human_bag(default_human_bag(), spec)
    probe = Probe(DOMAIN)
    skeletons = []
    probe.node.create_subscription(PoseArray, DEFAULT_TOPICS.glove_skeleton,
                                   lambda m: skeletons.append((time.monotonic(), pose_array_to_skeleton(m))),
                                   recording_qos())
    link = log_dir / "fsr_tty"
    player = NodeProcess("human_bag_player_node", DOMAIN, log_dir,
                         {"fsr_device_link": str(link), "autostart": False})
    samples = []
    try:
        player.wait_for_log("FSR serial device")
        wait_until(link.is_symlink, 30, "the pty symlink")
        port = serial.Serial(str(link), 115200, timeout=0.05)
        decoder = FsrStreamDecoder(spec.n_fingers)
        wait_until(lambda: probe.node.count_publishers(DEFAULT_TOPICS.glove_skeleton) > 0, 60, "the player")
        client = probe.node.create_client(Trigger,
                                          "/human_bag_player/start")
        assert client.wait_for_service(timeout_sec=30)
        client.call_async(Trigger.Request())
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and (len(samples) < bag.fsr_ns.size or len(skeletons) < bag.skeleton_ns.size):
            samples += [s for s in decoder.feed(port.read(port.in_waiting or 1)) if isinstance(s, FsrSample)]
            if "finished:" in player.output() and len(samples) >= bag.fsr_ns.size:
                break
        port.close()
        player.wait_for_log("finished:", timeout_s=30)
        code = player.interrupt()
    finally:
        player.kill()
        probe.close()
    assert code == 0, player.output()[-2000:]
    assert not link.exists()                                       # the device goes away with the player
    # Every FSR sample arrived in order with its counts (a pty loses nothing while read).
    assert [s.seq for s in samples] == list(range(bag.fsr_ns.size))
    assert np.array_equal(np.stack([s.counts for s in samples]), bag.fsr_counts)
    # The skeletons: all of them (loopback, one publisher), in order, at about the glove rate.
    assert len(skeletons) >= 0.9 * bag.skeleton_ns.size
    assert np.allclose(skeletons[0][1].positions, bag.skeleton_m[0])
    stamps = np.array([s.stamp_ns for _, s in skeletons]) * 1e-9
    assert np.all(np.diff(stamps) > 0)
    span = stamps[-1] - stamps[0]
    recorded = (bag.skeleton_ns[len(skeletons) - 1] - bag.skeleton_ns[0]) * 1e-9
    assert 0.8 * recorded < span < 3.0 * recorded
