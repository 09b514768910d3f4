"""The PoseStamped reader (frame, finiteness, rotation) and the bag playback schedule a player node follows."""
import math

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from test_msgs_bags import FA, FORCE_TOPIC, JOINT_TOPIC, JS, force_msg, joint_msg, write_raw_bag

from reforce_msgs_py.bags import write_reference_bag
from reforce_msgs_py.errors import MessageRejected
from reforce_msgs_py.playback import FORCE, JOINTS, Playback, PlaybackItem, load_playback
from reforce_msgs_py.validation import pose_stamped_to_arrays


def pose(frame="world", xyz=(0.1, 0.2, 0.3), wxyz=(2.0, 0.0, 0.0, 0.0)) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = xyz
    o = msg.pose.orientation
    o.w, o.x, o.y, o.z = wxyz
    return msg


# ------------------------------------------------------------------ pose
def test_pose_in_the_expected_or_an_empty_frame_gives_position_and_a_unit_quaternion():
    for frame in ("world", ""):
        got = pose_stamped_to_arrays(pose(frame, wxyz=(0.0, 0.0, 3.0, 4.0)), "world")
        np.testing.assert_array_equal(got.position_m, [0.1, 0.2, 0.3])
        np.testing.assert_allclose(got.quat_wxyz, [0.0, 0.0, 0.6, 0.8])     # (0, 0, 3, 4) / 5


@pytest.mark.parametrize("msg, reason", [
    (pose("camera"), "wrong_frame"),
    (pose(xyz=(0.0, math.nan, 0.0)), "non_finite"),
    (pose(wxyz=(math.inf, 0.0, 0.0, 0.0)), "non_finite"),
    (pose(wxyz=(0.0, 0.0, 0.0, 0.0)), "bad_quaternion"),
])
def test_bad_poses_are_rejected_with_their_reason(msg, reason):
    with pytest.raises(MessageRejected) as info:
        pose_stamped_to_arrays(msg, "world")
    assert info.value.reason == reason


# ------------------------------------------------------------------ playback
def items(offsets_ms, kind=JOINTS):
    return [PlaybackItem(kind, np.array([float(k)]), int(ms * 1_000_000)) for k, ms in enumerate(offsets_ms)]


def values(tick):
    return [float(item.value[0]) for item in tick.items]


def test_items_come_due_at_start_plus_their_offset():
    playback = Playback(items([0, 20, 20, 70]))
    assert playback.next_due_ns() is None and values(playback.due(10**12)) == []    # not started
    playback.start(1_000_000_000)
    assert playback.next_due_ns() == 1_000_000_000
    assert values(playback.due(999_999_999)) == []
    assert values(playback.due(1_000_000_000)) == [0.0]
    assert playback.next_due_ns() == 1_020_000_000
    assert values(playback.due(1_050_000_000)) == [1.0, 2.0]     # both 20 ms items, in order
    tick = playback.due(1_070_000_000)
    assert values(tick) == [3.0] and tick.finished
    assert not playback.playing and playback.finished_at_ns == 1_070_000_000
    assert playback.published == 4 and playback.plays == 1


def test_a_looped_playback_starts_over_one_median_interval_after_the_last_item():
    playback = Playback(items([0, 10, 20, 50]), loop=True)    # intervals 10, 10, 30 ms: median 10 ms
    playback.start(0)
    tick = playback.due(50_000_000)
    assert values(tick) == [0.0, 1.0, 2.0, 3.0] and not tick.finished and playback.playing
    assert playback.next_due_ns() == 60_000_000
    assert values(playback.due(70_000_000)) == [0.0, 1.0]


def test_stop_and_restart():
    playback = Playback(items([0, 10, 20]))
    playback.start(0)
    playback.due(10_000_000)
    assert playback.stop() and not playback.stop()
    assert playback.next_due_ns() is None and values(playback.due(10**9)) == []
    assert playback.index == 2
    playback.start(5_000_000_000)
    assert playback.index == 0 and playback.plays == 2 and playback.next_due_ns() == 5_000_000_000


def test_a_playback_refuses_no_items_and_items_out_of_order():
    with pytest.raises(ValueError, match="at least one"):
        Playback([])
    with pytest.raises(ValueError, match="record order"):
        Playback(items([0, 20, 10]))


def test_load_playback_keeps_record_order_and_skips_invalid_messages(tmp_path, spec):
    times = np.array([0.0, 0.01, 0.03])
    q = np.tile(0.5 * (spec.lower + spec.upper), (3, 1))
    f = np.array([[0.1] * spec.n_fingers, [0.2] * spec.n_fingers, [0.3] * spec.n_fingers])
    bag = write_reference_bag(tmp_path / "bag", times + 2.0, q, f, spec)
    loaded, drops = load_playback(bag, spec)
    assert drops.total == 0
    assert [item.kind for item in loaded] == [JOINTS, FORCE] * 3
    assert [item.offset_ns for item in loaded] == [0, 0, 10_000_000, 10_000_000, 30_000_000, 30_000_000]
    np.testing.assert_allclose(loaded[3].value, 0.2, atol=1e-7)

    names = list(spec.joint_names)
    raw = write_raw_bag(tmp_path / "raw", [
        (JOINT_TOPIC, JS, 5, joint_msg(names[:-1], q[0][:-1])),            # missing joint: skipped
        (FORCE_TOPIC, FA, 7, force_msg([0.1] * spec.n_fingers)),
        (JOINT_TOPIC, JS, 9, joint_msg(names, q[0])),
    ])
    loaded, drops = load_playback(raw, spec)
    assert [(item.kind, item.offset_ns) for item in loaded] == [(FORCE, 0), (JOINTS, 2)]
    assert drops.counts == {"missing_joint": 1}


def test_load_playback_refuses_a_bag_without_a_valid_message(tmp_path, spec):
    raw = write_raw_bag(tmp_path / "raw", [(JOINT_TOPIC, JS, 5, joint_msg(["elbow"], [0.0])),
                                           (FORCE_TOPIC, FA, 6, force_msg([math.nan] * spec.n_fingers))])
    with pytest.raises(ValueError, match="no valid reference messages"):
        load_playback(raw, spec)
