"""Streaming translation: the reference read from the bag chunk by chunk, the closed loop stepped chunk
by chunk, the robot bag written and the metrics accumulated as it goes, give what the whole-trajectory
path gives (``translate`` on whole arrays, ``rollout_batch``, ``score_episode``)."""
from __future__ import annotations

import numpy as np
import pytest

from reforce_core.bags.align import AlignmentError
from reforce_core.controllers.base import Controller
from reforce_core.controllers.registry import make_controller
from reforce_core.data.hold import hold_result
from reforce_core.evaluation.metrics import EpisodeScoreAccumulator, score_episode
from reforce_core.evaluation.rollout import ScenarioStepper, rollout_batch
from reforce_core.evaluation.translate import array_chunks, scenario_from_scene, translate, translate_stream
from reforce_core.sim.scene_file import SCENE_FILE, load_scene
from reforce_msgs_py.bags import iter_bag_messages, read_reference_bag, write_reference_bag
from reforce_ros.bag_pipeline import reference_bag_chunks, resample_reference, translate_bag
from reforce_ros.demo import default_bag


@pytest.fixture(scope="module")
def shipped():
    """The shipped reference bag, its scene and its reference on the control clock (the whole arrays)."""
    from reforce_core.hand.spec import load_hand_spec

    spec = load_hand_spec()
    bag = default_bag()
    scene = load_scene(bag)
    clock, q_ref, f_ref = resample_reference(read_reference_bag(bag, spec), scene.control_rate_hz)
    return spec, bag, scene, clock, q_ref, f_ref


def assert_same_outcome(streamed: dict, whole: dict) -> None:
    """Equal metrics: counts, flags and phases exactly; sums of floats to their summation order."""
    assert streamed.keys() == whole.keys()
    for key, value in whole.items():
        if isinstance(value, float):
            assert streamed[key] == pytest.approx(value, rel=1e-12, abs=1e-15), key
        elif isinstance(value, list) and value and isinstance(value[0], float):
            np.testing.assert_allclose(streamed[key], value, rtol=1e-12, atol=1e-15, err_msg=key)
        else:
            assert streamed[key] == value, key


@pytest.mark.parametrize("chunk_steps", [1, 7, 1000])
def test_reference_chunks_are_the_resampled_reference(shipped, chunk_steps):
    spec, bag, scene, clock, q_ref, f_ref = shipped
    chunks = list(reference_bag_chunks(bag, spec, scene.control_rate_hz, chunk_steps))
    assert all(len(c[0]) == chunk_steps for c in chunks[:-1]) and 1 <= len(chunks[-1][0]) <= chunk_steps
    np.testing.assert_array_equal(np.concatenate([c[0] for c in chunks]), clock)
    np.testing.assert_array_equal(np.concatenate([c[1] for c in chunks]), q_ref)
    np.testing.assert_array_equal(np.concatenate([c[2] for c in chunks]), f_ref)


def test_reference_chunks_of_a_jittered_bag_and_a_gap(shipped, tmp_path):
    """Recorded timing: samples off the clock by up to 4 ms (as-of picks the newest earlier one), and a
    gap longer than the maximum age, refused by both readers."""
    spec, bag, scene, *_ = shipped
    track = read_reference_bag(bag, spec)
    rng = np.random.default_rng(3)
    times = np.arange(len(track.times_s)) * 0.01 + rng.uniform(0.0, 0.004, len(track.times_s))
    jittered = write_reference_bag(tmp_path / "jittered", times, track.q_ref, track.force_ref, spec,
                                   start_ns=track.start_ns)
    whole = resample_reference(read_reference_bag(jittered, spec), 100.0)
    chunks = list(reference_bag_chunks(jittered, spec, 100.0, 13))
    for i in range(3):
        np.testing.assert_array_equal(np.concatenate([c[i] for c in chunks]), whole[i])
    gap_times = times.copy()
    gap_times[40:] += 0.2
    gapped = write_reference_bag(tmp_path / "gapped", gap_times, track.q_ref, track.force_ref, spec,
                                 start_ns=track.start_ns)
    with pytest.raises(AlignmentError):
        resample_reference(read_reference_bag(gapped, spec), 100.0)
    with pytest.raises(AlignmentError, match=r"gapped.*/reforce/reference/joint_states.*maximum age"):
        list(reference_bag_chunks(gapped, spec, 100.0))


def test_the_stepper_in_chunks_is_rollout_batch(shipped):
    spec, bag, scene, clock, q_ref, f_ref = shipped
    scenario = scenario_from_scene(scene, q_ref, f_ref, spec)
    (whole,) = rollout_batch(make_controller("admittance", spec), [scenario], spec)
    stepper = ScenarioStepper(make_controller("admittance", spec), scenario, spec)
    parts = [stepper.run(scenario.q_ref[lo:lo + 29], scenario.force_ref[lo:lo + 29], scenario.lift_m[lo:lo + 29])
             for lo in range(0, scenario.n_steps, 29)]
    for key in ("q_obs", "q_cmd", "force", "force_true", "palm_pose", "object_pose"):
        np.testing.assert_array_equal(np.concatenate([getattr(p, key) for p in parts]), getattr(whole, key), key)
    assert not stepper.failed and stepper.steps == scenario.n_steps


@pytest.mark.parametrize("controller,metric_force,delay", [("replay", "true", 0), ("admittance", "measured", 1),
                                                           ("reforce", "true", 0)])
def test_streamed_metrics_equal_the_whole_trajectory_metrics(shipped, tmp_path, controller, metric_force, delay):
    spec, bag, scene, clock, q_ref, f_ref = shipped
    _, trajectory, whole = translate(scene, q_ref, f_ref, controller, spec, metric_force=metric_force,
                                     command_delay_steps=delay)
    assert not whole.failed and whole.n_steps == len(clock)
    streamed = translate_bag(bag, tmp_path / "robot", controller, spec=spec, metric_force=metric_force,
                             command_delay_steps=delay, chunk_steps=64)
    assert streamed["steps"] == len(clock)
    assert_same_outcome(streamed["metrics"], whole.to_dict())
    assert streamed["physics_s"] > 0


def test_the_robot_bag_written_in_chunks_is_the_bag_written_whole(shipped, tmp_path):
    spec, bag, *_ = shipped
    translate_bag(bag, tmp_path / "chunked", "replay", spec=spec, chunk_steps=50)
    translate_bag(bag, tmp_path / "whole", "replay", spec=spec, chunk_steps=10**6)
    chunked = [(m.topic, m.timestamp_ns, bytes(m.msg)) for m in iter_bag_messages(tmp_path / "chunked", raw=True)]
    whole = [(m.topic, m.timestamp_ns, bytes(m.msg)) for m in iter_bag_messages(tmp_path / "whole", raw=True)]
    assert chunked == whole and len(whole) == 5 * len(read_reference_bag(bag, spec).times_s)
    assert (tmp_path / "chunked" / SCENE_FILE).is_file()


class NotFiniteAt(Controller):
    """Replay that commands NaN from one step on: the rollout ends there as failed."""

    name = "not_finite_at"

    def __init__(self, spec, step: int):
        super().__init__(spec)
        self.inner, self.at, self.t = make_controller("replay", spec), step, 0

    def reset(self, q_initial):
        self.inner.reset(q_initial)
        self.t = 0

    def step(self, observation, reference):
        self.t += 1
        q = self.inner.step(observation, reference)
        return q * np.nan if self.t > self.at else q


def test_a_failed_rollout_ends_both_paths_at_the_same_step(shipped):
    spec, bag, scene, clock, q_ref, f_ref = shipped
    _, trajectory, whole = translate(scene, q_ref, f_ref, "replay", spec, built_controller=NotFiniteAt(spec, 100))
    sink = []
    streamed = translate_stream(scene, array_chunks(clock, q_ref, f_ref, 30), "replay", spec,
                                built_controller=NotFiniteAt(spec, 100),
                                on_chunk=lambda c, q, f, t: sink.append(len(c)))
    assert whole.failed and streamed.outcome.failed
    assert streamed.outcome.to_dict() == whole.to_dict()
    assert streamed.steps == sum(sink) == trajectory.q_obs.shape[0] == 101


def test_the_accumulator_is_score_episode_on_uneven_chunks():
    rng = np.random.default_rng(7)
    steps, fingers, rate = 503, 5, 100.0
    force = rng.uniform(0, 1.2, (steps, fingers))
    force_ref = rng.uniform(0, 1.0, (steps, fingers))
    force_true = force * 0.9
    force_true[:, 4] = 0.0   # one finger that never touches
    object_pose = rng.normal(0, 0.01, (steps, 7))
    palm_pose = rng.normal(0, 0.01, (steps, 7))
    timeline = {"squeeze_end": 1.234, "hold_end": 4.5}
    whole = score_episode("c", 1, "cup", "nominal", 0, force, force_ref, force_true, 1.0,
                          hold_result(object_pose, palm_pose, timeline, rate), timeline, rate)
    scorer = EpisodeScoreAccumulator(fingers, 1.0, rate, watch_steps=[round(v * rate) for v in timeline.values()])
    cuts = [0, 1, 17, 123, 124, 400, steps]
    for lo, hi in zip(cuts[:-1], cuts[1:]):
        scorer.update(force[lo:hi], force_ref[lo:hi], force_true[lo:hi], object_pose[lo:hi], palm_pose[lo:hi])
    streamed = scorer.outcome("c", 1, "cup", "nominal", 0, timeline)
    assert whole.over_force and whole.over_force_phase is not None
    assert_same_outcome(streamed.to_dict(), whole.to_dict())
    with pytest.raises(ValueError, match="watched"):
        scorer.outcome("c", 1, "cup", "nominal", 0, {"squeeze_end": 2.0, "hold_end": 4.5})


# ------------------------------------------------------------------ human bags
def _human_reference_whole(bag, spec):
    from reforce_ros.bag_pipeline import reference_of_human_bag

    return reference_of_human_bag(bag, spec, 100.0)


def _write_human_bag_with_lag(path, source, spec, lag_ns: int):
    """The shipped human bag's messages re-recorded with each skeleton's header stamp ``lag_ns`` before its
    record time (a glove stamping at capture, the recorder logging at arrival)."""
    import shutil

    from reforce_msgs_py.bags import BagRecorder
    from reforce_msgs_py.human_bags import (
        FSR,
        INT32_ARRAY_TYPE,
        POSE_ARRAY_TYPE,
        SKELETON,
        _counts_array,
        _pose_array,
        iter_human_bag,
    )
    from reforce_msgs_py.topics import DEFAULT_TOPICS

    topics = {DEFAULT_TOPICS.glove_skeleton: POSE_ARRAY_TYPE, DEFAULT_TOPICS.human_fsr_counts: INT32_ARRAY_TYPE}
    with BagRecorder(path, topics) as bag:
        for kind, record_ns, _, value in iter_human_bag(source, spec):
            if kind == SKELETON:
                bag.write_message(DEFAULT_TOPICS.glove_skeleton, record_ns,
                                  _pose_array(value, record_ns - lag_ns, "glove"))
            else:
                assert kind == FSR
                bag.write_message(DEFAULT_TOPICS.human_fsr_counts, record_ns, _counts_array(value))
    for name in ("scene.json", "retarget.yaml", "fsr_calibration.yaml"):
        shutil.copyfile(source / name, path / name)
    return path


@pytest.mark.parametrize("chunk_steps", [1, 64, 1000])
def test_human_bag_chunks_are_the_whole_bag_reference(shipped, chunk_steps):
    from reforce_core.paths import bags_dir
    from reforce_ros.bag_pipeline import HumanBagChunks

    spec = shipped[0]
    bag = bags_dir() / "cylinder_human"
    whole = _human_reference_whole(bag, spec)
    chunks = HumanBagChunks(bag, spec, 100.0, chunk_steps)
    parts = list(chunks)
    for i, key in enumerate(("clock_ns", "q_ref", "force_ref")):
        np.testing.assert_array_equal(np.concatenate([p[i] for p in parts]), getattr(whole, key), key)
    assert (chunks.dropped_skeletons, chunks.held_ticks) == (whole.dropped_skeletons, whole.held_ticks)


def test_skeleton_stamps_behind_their_record_times(shipped, tmp_path):
    """Within the stream's window (30 ms) the streamed reference is exact; far behind (2 s) translate_bag
    notices and takes the whole-bag path, with the same result."""
    from reforce_core.bags.human import StreamOutOfOrder
    from reforce_core.paths import bags_dir
    from reforce_ros.bag_pipeline import HumanBagChunks

    spec = shipped[0]
    source = bags_dir() / "cylinder_human"
    near = _write_human_bag_with_lag(tmp_path / "near", source, spec, 30_000_000)
    whole = _human_reference_whole(near, spec)
    parts = list(HumanBagChunks(near, spec, 100.0, 50))
    np.testing.assert_array_equal(np.concatenate([p[1] for p in parts]), whole.q_ref)
    np.testing.assert_array_equal(np.concatenate([p[0] for p in parts]), whole.clock_ns)

    far = _write_human_bag_with_lag(tmp_path / "far", source, spec, 2_000_000_000)
    with pytest.raises(StreamOutOfOrder):
        list(HumanBagChunks(far, spec, 100.0, 50))
    result = translate_bag(far, tmp_path / "far_robot", "replay", spec=spec)
    assert result["source"]["streamed"] is False
    assert result["steps"] == len(_human_reference_whole(far, spec).clock_ns)
    streamed = translate_bag(near, tmp_path / "near_robot", "replay", spec=spec, chunk_steps=64)
    assert streamed["source"]["streamed"] is True and streamed["steps"] == len(whole.clock_ns)
