"""reforce bag2dataset: robot bags -> a dataset in the gen-data format, to the sample; bad input gets a
one-line error naming bag and topic; outputs are atomic; reforce train reads the result."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest
from bag_test_helpers import START_NS, bag_of_episode, write_raw_bag
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from reforce_core.bags.dataset import BagDatasetConfig, assign_splits
from reforce_core.data.storage import DatasetReader
from reforce_msgs_py.bags import TYPESTORE, force_message, iter_bag_messages
from reforce_msgs_py.errors import BagError
from reforce_msgs_py.topics import DEFAULT_TOPICS
from reforce_ros.bag_pipeline import bags_to_dataset
from reforce_ros.cli import main as main_for_tests

JS, FA = "sensor_msgs/msg/JointState", "std_msgs/msg/Float32MultiArray"
Q, F, CMD = DEFAULT_TOPICS.xhand_joint_states, DEFAULT_TOPICS.xhand_fingertip_force, DEFAULT_TOPICS.xhand_joint_command


def copy_bag(src, dst, keep=lambda m: True, change=lambda m: m, storage=StoragePlugin.MCAP):
    """Rewrite a bag message by message, dropping or changing some."""
    records = []
    for m in iter_bag_messages(src):
        if keep(m):
            m = change(m)
            records.append((m.topic, m.msgtype, m.timestamp_ns, m.msg))
    return write_raw_bag(dst, records, storage=storage)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_reproduces_a_generated_episode_to_the_sample(tmp_path, spec, episodes, storage):
    record = episodes[45]
    bag = bag_of_episode(tmp_path / "ep45", record, spec, storage=storage)
    reader, report = bags_to_dataset([bag], tmp_path / "data")
    (index,) = reader.episode_indices()
    got = reader.read_episode(index)
    assert got.n_steps == record.n_steps
    np.testing.assert_array_equal(got.q_obs, record.q_obs)
    np.testing.assert_array_equal(got.q_cmd, record.q_cmd)
    np.testing.assert_allclose(got.force, record.force, atol=1e-6)   # float32 on the wire
    assert got.params["start_ns"] == START_NS
    topics = report[str(bag)]["topics"]
    assert topics[Q]["time_source"] == "header" and topics[F]["time_source"] == "log"
    assert topics[Q]["rate_hz"] == pytest.approx(100.0) and topics[Q]["gaps"] == 0
    meta = reader.meta
    assert meta["control_rate_hz"] == 100.0 and meta["joint_names"] == list(spec.joint_names)
    assert "force_true" in meta["unobserved_arrays"] and meta["bag_report"][str(bag)]["steps"] == record.n_steps


def test_late_commands_and_jittered_stamps_still_align_to_the_step(tmp_path, spec, episodes):
    record = episodes[3]
    bag = bag_of_episode(tmp_path / "late", record, spec, command_delay_s=0.008)
    got = bags_to_dataset([bag], tmp_path / "data")[0].read_episode(0)
    np.testing.assert_array_equal(got.q_cmd, record.q_cmd)
    np.testing.assert_array_equal(got.q_obs, record.q_obs)


def test_marker_topic_cuts_episodes(tmp_path, spec, episodes):
    a, b = episodes[45], episodes[3]
    first = bag_of_episode(tmp_path / "a", a, spec)
    offset = START_NS + 10 * 10**9
    second = bag_of_episode(tmp_path / "b", b, spec, start_ns=offset)
    types = TYPESTORE.types
    marker = "/reforce/episode_start"
    records = [(marker, "std_msgs/msg/String", START_NS - 1000, types["std_msgs/msg/String"](data="a")),
               (marker, "std_msgs/msg/String", offset - 1000, types["std_msgs/msg/String"](data="b"))]
    for bag in (first, second):
        records += [(m.topic, m.msgtype, m.timestamp_ns, m.msg) for m in iter_bag_messages(bag)]
    joined = write_raw_bag(tmp_path / "joined", sorted(records, key=lambda r: r[2]))
    reader, _ = bags_to_dataset([joined], tmp_path / "data", BagDatasetConfig(marker_topic=marker))
    got = [reader.read_episode(i) for i in reader.episode_indices()]
    assert [g.n_steps for g in got] == [a.n_steps, b.n_steps]
    np.testing.assert_array_equal(got[1].q_cmd, b.q_cmd)
    with pytest.raises(BagError, match="lacks the marker topic /nope"):
        bags_to_dataset([first], tmp_path / "data", BagDatasetConfig(marker_topic="/nope"))


def test_splits_fixed_by_seed():
    config = BagDatasetConfig(split_seed=4)
    splits = assign_splits(10, config)
    assert splits == assign_splits(10, BagDatasetConfig(split_seed=4))
    assert splits.count("train") == 8 and splits.count("val") == 1 and splits.count("test") == 1
    assert assign_splits(2, config).count("val") == 1
    assert splits != assign_splits(10, BagDatasetConfig(split_seed=5))


# ----------------------------------------------------------------- bad input
def test_gap_longer_than_the_max_age(tmp_path, spec, episodes):
    bag = bag_of_episode(tmp_path / "ep", episodes[45], spec)
    gap = copy_bag(bag, tmp_path / "gap", keep=lambda m: not (m.topic == F and
                                                               START_NS + 10**9 < m.timestamp_ns < START_NS + 12 * 10**8))
    with pytest.raises(BagError, match=rf"^bag {gap}: {F}: no value within the maximum age 0.050 s"):
        bags_to_dataset([gap], tmp_path / "data")
    # A larger maximum age bridges it; a single lost message never needs one.
    bags_to_dataset([gap], tmp_path / "data", BagDatasetConfig(max_age_s={"force": 0.25}))


def test_dropped_messages_are_counted(tmp_path, spec, episodes):
    bag = bag_of_episode(tmp_path / "ep", episodes[45], spec)

    def nan_force(m):
        if m.topic == F and m.timestamp_ns == START_NS + 10**9:
            msg = force_message(np.zeros(spec.n_fingers), spec)
            msg.data[:] = np.nan
            return m._replace(msg=msg)
        return m

    bad = copy_bag(bag, tmp_path / "nan", change=nan_force)
    _, report = bags_to_dataset([bad], tmp_path / "data")
    row = report[str(bad)]["topics"][F]
    assert row["dropped"] == 1 and row["dropped_by_reason"] == {"non_finite": 1}


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_truncated_bag(tmp_path, spec, episodes, storage):
    bag = bag_of_episode(tmp_path / "ep", episodes[45], spec, storage=storage)
    (data_file,) = [p for p in bag.iterdir() if p.name != "metadata.yaml"]
    os.truncate(data_file, data_file.stat().st_size // 2)
    with pytest.raises(BagError, match=rf"bag {bag}.*(corrupt or truncated)") as info:
        bags_to_dataset([bag], tmp_path / "data")
    assert "\n" not in str(info.value)
    assert not (tmp_path / "data").exists()


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_corrupt_bag(tmp_path, spec, episodes, storage):
    bag = bag_of_episode(tmp_path / "ep", episodes[45], spec, storage=storage)
    (data_file,) = [p for p in bag.iterdir() if p.name != "metadata.yaml"]
    data = bytearray(data_file.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 4096] = os.urandom(4096)
    data_file.write_bytes(bytes(data))
    with pytest.raises(BagError, match=rf"bag {bag}"):
        bags_to_dataset([bag], tmp_path / "data")


def test_required_topic_missing(tmp_path, spec, episodes):
    bag = bag_of_episode(tmp_path / "ep", episodes[45], spec)
    no_command = copy_bag(bag, tmp_path / "nocmd", keep=lambda m: m.topic != CMD)
    with pytest.raises(BagError, match=rf"bag {no_command} lacks the required topic {CMD} \(q_cmd\)"):
        bags_to_dataset([no_command], tmp_path / "data")


def test_unknown_and_wrong_message_types(tmp_path, spec, episodes):
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg("float64 x", "my_robot_msgs/msg/Thing"))
    thing = store.types["my_robot_msgs/msg/Thing"](x=1.0)
    bag = bag_of_episode(tmp_path / "ep", episodes[45], spec)
    records = [(m.topic, m.msgtype, m.timestamp_ns, m.msg) for m in iter_bag_messages(bag) if m.topic != Q]
    unknown = write_raw_bag(tmp_path / "unknown", records + [(Q, "my_robot_msgs/msg/Thing", START_NS, thing)],
                            typestore=store)
    with pytest.raises(BagError, match=rf"bag {unknown}: {Q} has the unknown message type my_robot_msgs/msg/Thing"):
        bags_to_dataset([unknown], tmp_path / "data")
    wrong = write_raw_bag(tmp_path / "wrong", records + [(Q, FA, START_NS, force_message(np.zeros(5), spec))])
    with pytest.raises(BagError, match=rf"bag {wrong}: {Q} holds {FA}, expected {JS}"):
        bags_to_dataset([wrong], tmp_path / "data")


def test_joint_names_of_another_hand(tmp_path, spec, episodes):
    bag = bag_of_episode(tmp_path / "ep", episodes[45], spec)

    def left_hand(m):
        if m.topic == Q:
            m.msg.name = [n.replace("right", "left") for n in m.msg.name]
        return m

    other = copy_bag(bag, tmp_path / "left", change=left_hand)
    with pytest.raises(BagError, match=rf"bag {other}: {Q} message 0: another hand than {spec.name}") as info:
        bags_to_dataset([other], tmp_path / "data")
    assert info.value.reason == "unknown_joint"


def test_empty_bag(tmp_path, spec):
    with Writer(tmp_path / "empty", version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        writer.add_connection(Q, JS, typestore=TYPESTORE)
    with pytest.raises(BagError, match=rf"bag {tmp_path / 'empty'} is empty"):
        bags_to_dataset([tmp_path / "empty"], tmp_path / "data")


# ----------------------------------------------------------------- outputs
def test_atomic_output_rerun_replaces_and_failure_keeps_the_previous(tmp_path, spec, episodes):
    good = bag_of_episode(tmp_path / "a", episodes[45], spec)
    other = bag_of_episode(tmp_path / "b", episodes[3], spec)
    out = tmp_path / "data"
    bags_to_dataset([good], out)
    reader, _ = bags_to_dataset([good, other], out)           # a re-run replaces
    assert len(reader) == 2
    broken = copy_bag(good, tmp_path / "broken", keep=lambda m: m.topic != F)
    with pytest.raises(BagError):
        bags_to_dataset([other, broken], out)
    assert len(DatasetReader(out)) == 2                        # nothing written half
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []
    (tmp_path / "not_a_dataset").mkdir()
    with pytest.raises(ValueError, match="not a ReForce dataset"):
        bags_to_dataset([good], tmp_path / "not_a_dataset")


def test_cli_prints_the_report_and_train_reads_the_output(tmp_path, spec, episodes, capsys):
    bags = tmp_path / "bags"
    bags.mkdir()
    for i, record in episodes.items():
        bag_of_episode(bags / f"ep{i}", record, spec)
    out = tmp_path / "data"
    assert main_for_tests(["bag2dataset", str(bags), "--out", str(out), "--quiet", "--split-seed", "0"]) == 0
    text = capsys.readouterr().out
    assert f"{Q}" in text and "100.0 Hz" in text and f"wrote {out}: 3 episodes" in text
    summary = DatasetReader(out).summary()
    assert summary["splits"]["val"]["episodes"] >= 1 and summary["splits"]["train"]["episodes"] >= 1
    run = tmp_path / "run"
    assert main_for_tests(["train", "--data", str(out), "--out", str(run), "--set", "train.epochs=1",
                           "--set", "train.steps_per_epoch=2", "--set", "train.batch_size=32", "--quiet"]) == 0
    assert (run / "tracker.pt").is_file()
    history = json.loads((run / "history.json").read_text())
    assert len(history["val_loss"]) == 1 and np.isfinite(history["val_loss"][0])
    assert main_for_tests(["bag2dataset", str(tmp_path / "absent"), "--out", str(out), "--quiet"]) == 2
    assert "error: no bag at" in capsys.readouterr().err


def test_on_gap_split_cuts_the_episode_at_the_gap(tmp_path, spec, episodes):
    record = episodes[45]
    bag = bag_of_episode(tmp_path / "ep", record, spec)
    cut_lo, cut_hi = START_NS + 10**9, START_NS + 12 * 10**8      # 1.0 - 1.2 s: 19 force samples lost
    gap = copy_bag(bag, tmp_path / "gap", keep=lambda m: not (m.topic == F and cut_lo < m.timestamp_ns < cut_hi))
    reader, report = bags_to_dataset([gap], tmp_path / "data", BagDatasetConfig(on_gap="split"))
    first, second = (reader.read_episode(i) for i in reader.episode_indices())
    assert report[str(gap)]["episodes"] == 2
    # The first piece ends at the last force before the gap, the second starts at the first after it.
    assert first.n_steps == 101 and first.params["start_ns"] == START_NS
    assert second.params["start_ns"] == cut_hi and first.n_steps + second.n_steps == record.n_steps - 19
    np.testing.assert_array_equal(second.q_obs, record.q_obs[120:])
    np.testing.assert_array_equal(second.q_cmd, record.q_cmd[120:])
