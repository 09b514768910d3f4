"""Bags -> datasets and bags -> translated robot bags: the wire contract's bag reader and writer
(``reforce_msgs_py.bags``) around the ROS-free core (``reforce_core.bags``).

It lives in reforce_ros, as ``reforce make-bag`` does, because it joins the message layer and the
core; it imports no rclpy.
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
from tqdm import tqdm

from reforce_core.bags.align import AlignmentError, AsOfClock, TopicStream, align_stream, control_clock, stream_report
from reforce_core.bags.dataset import (
    ROLES,
    BagDatasetConfig,
    align_episode,
    gap_free_windows,
    segment_bounds,
    write_bag_dataset,
)
from reforce_core.bags.human import (
    FSR_EVENT,
    SKELETON_EVENT,
    HumanReference,
    HumanReferenceStream,
    StreamOutOfOrder,
    human_reference,
)
from reforce_core.evaluation.evaluate import EvalConfig, controller_options
from reforce_core.evaluation.translate import array_chunks, translate_stream
from reforce_core.hand.spec import HandSpec, load_hand_spec
from reforce_core.human.fsr_calibration import FsrCalibration
from reforce_core.parallel import ParallelConfig, map_tasks
from reforce_core.retarget.config import RetargetConfig
from reforce_core.sim.scene_file import SCENE_FILE, load_scene
from reforce_msgs_py.bags import (
    RobotBagWriter,
    bag_topics,
    iter_reference_samples,
    read_robot_streams,
)
from reforce_msgs_py.errors import BagError
from reforce_msgs_py.human_bags import FSR, SKELETON, iter_human_bag, read_human_bag
from reforce_msgs_py.topics import DEFAULT_TOPICS, Topics


def bag_episodes(bag, spec: HandSpec, config: BagDatasetConfig, topics: Topics = DEFAULT_TOPICS):
    """(aligned episodes, per-topic report, pieces between gaps left out as too short) of one robot bag;
    ``BagError`` naming bag and topic on bad input."""
    bag = Path(bag)
    streams, markers = read_robot_streams(bag, spec, topics=topics, roles=ROLES, required=ROLES,
                                          marker_topic=config.marker_topic)
    report = {stream.topic: stream_report(stream) for stream in streams.values()}
    start = min(int(s.times_ns.min()) for s in streams.values())
    end = max(int(s.times_ns.max()) for s in streams.values())
    if markers is not None and markers.size == 0:
        raise BagError(f"bag {bag}: the marker topic {config.marker_topic} has no messages")
    episodes = []
    windows = segment_bounds(markers, start, end)
    if config.on_gap == "split":
        windows = [piece for lo, hi in windows
                   for piece in gap_free_windows({r: s.window(lo, hi) for r, s in streams.items()}, config, lo, hi)]
    short = 0
    for segment, (lo, hi) in enumerate(windows):
        window = {role: stream.window(lo, hi) for role, stream in streams.items()}
        where = f"bag {bag}: " if len(windows) == 1 else f"bag {bag}: episode {segment} (from {lo} ns): "
        try:
            episodes.append(align_episode(window, config, where, source=str(bag), segment=segment))
        except AlignmentError as err:
            if config.on_gap == "split" and ("only" in str(err) or "no messages" in str(err)
                                             or "never overlap" in str(err)):
                short += 1      # a piece between two gaps too short to be an episode
                continue
            raise BagError(str(err)) from None
    if not episodes:
        raise BagError(f"bag {bag}: no piece between gaps is {config.min_steps} control steps long")
    return episodes, report, short


def bags_to_dataset(bags, out, config: BagDatasetConfig | None = None, spec: HandSpec | None = None,
                    topics: Topics = DEFAULT_TOPICS, progress: bool = False):
    """Convert robot bags to a dataset at ``out`` (atomic; replaces a dataset there); (reader, report)."""
    config = config or BagDatasetConfig()
    spec = spec or load_hand_spec()
    bags = [Path(b) for b in bags]
    if not bags:
        raise ValueError("name at least one bag")
    episodes, report = [], {}
    for bag in tqdm(bags, unit="bag", desc="bag2dataset", disable=not progress):
        found, rows, short = bag_episodes(bag, spec, config, topics)
        episodes.extend(found)
        report[str(bag)] = {"episodes": len(found), "steps": sum(e.n_steps for e in found),
                            "short_pieces_left_out": short, "topics": rows}
    reader = write_bag_dataset(out, episodes, spec, config, report)
    return reader, report


# ===================================================================== translate
TRANSLATION_FILE = "translation.json"


def resample_reference(track, rate_hz: float, max_age_s: float = 0.05):
    """(q* [T, J], F* [T, F]) of a reference track on a control clock at ``rate_hz`` from its first sample
    (as-of sampling: a recorded reference with jitter lands on the clock the rollout steps)."""
    times = track.times_ns
    clock = control_clock(int(times[0]), int(times[-1]), rate_hz)
    q = align_stream(TopicStream("q*", times, track.q_ref), clock, max_age_s)
    f = align_stream(TopicStream("F*", times, track.force_ref), clock, max_age_s)
    return clock, q, f


TRANSLATE_CHUNK_STEPS = 1000
"""Control steps ``translate_bag`` holds at a time (10 s at 100 Hz): its memory does not grow with the bag."""


def reference_bag_chunks(bag, spec: HandSpec, rate_hz: float, chunk_steps: int = TRANSLATE_CHUNK_STEPS,
                         max_age_s: float = 0.05, topics: Topics = DEFAULT_TOPICS):
    """``resample_reference(read_reference_bag(bag))`` as chunks of (clock [k] ns, q* [k, J] rad, F* [k, F] N),
    the bag read only as far as the chunks asked for so far need (``iter_reference_samples``, ``AsOfClock``)."""
    if int(chunk_steps) < 1:
        raise ValueError(f"chunk_steps must be >= 1, got {chunk_steps}")
    clock = AsOfClock(topics.reference_joint_states, rate_hz, max_age_s, where=f"bag {bag}: ")
    ticks: list = []

    def stacked(rows):
        return (np.array([t for t, _ in rows], dtype=np.int64), np.stack([v[0] for _, v in rows]),
                np.stack([v[1] for _, v in rows]))

    for ns, q, f in iter_reference_samples(bag, spec, topics=topics):
        ticks.extend(clock.push(ns, (q, f)))
        while len(ticks) >= chunk_steps:
            yield stacked(ticks[:chunk_steps])
            del ticks[:chunk_steps]
    ticks.extend(clock.finish())
    for lo in range(0, len(ticks), chunk_steps):
        yield stacked(ticks[lo:lo + chunk_steps])


RETARGET_FILE = "retarget.yaml"
FSR_CALIBRATION_FILE = "fsr_calibration.yaml"


def _beside(bag: Path, name: str) -> Path | None:
    path = Path(bag) / name
    return path if path.is_file() else None


def is_human_bag(bag) -> bool:
    """A bag with the glove skeleton and no reference joint states is a human demonstration."""
    topics = bag_topics(bag)
    return DEFAULT_TOPICS.glove_skeleton in topics and DEFAULT_TOPICS.reference_joint_states not in topics


def _human_bag_inputs(bag: Path, spec: HandSpec, retarget_config=None, fsr_calibration=None):
    """(retargeting config, FSR calibration) of a human bag: the files given, else beside the bag (the shipped
    retargeting config when there is none); a missing calibration is an error naming the bag."""
    calibration_path = fsr_calibration or _beside(bag, FSR_CALIBRATION_FILE)
    if calibration_path is None:
        raise BagError(f"bag {bag} is a human bag but has no {FSR_CALIBRATION_FILE} beside it; pass --fsr-calibration")
    config_path = retarget_config or _beside(bag, RETARGET_FILE)
    config = RetargetConfig.from_yaml(config_path) if config_path else RetargetConfig.shipped(spec.name)
    return config, FsrCalibration.from_yaml(calibration_path)


def reference_of_human_bag(bag, spec: HandSpec, control_rate_hz: float, *, retarget_config=None,
                           fsr_calibration=None) -> HumanReference:
    """(q*, F*) of a human bag on the control clock (``reforce_core.bags.human``), the whole bag at once; the
    retargeting config and FSR calibration as ``_human_bag_inputs`` finds them."""
    bag = Path(bag)
    config, calibration = _human_bag_inputs(bag, spec, retarget_config, fsr_calibration)
    recorded = read_human_bag(bag, spec)
    try:
        return human_reference(recorded.skeleton_stamp_ns, recorded.skeleton_m, recorded.fsr_ns, recorded.fsr_counts,
                               spec, config, calibration, control_rate_hz=control_rate_hz)
    except ValueError as err:
        raise BagError(f"bag {bag}: {err}") from None


class HumanBagChunks:
    """``reference_of_human_bag`` as ``translate_stream`` chunks, the bag read as they are asked for
    (``iter_human_bag`` into ``HumanReferenceStream``); ``dropped_skeletons`` and ``held_ticks`` once read
    through. Raises ``StreamOutOfOrder`` for a bag whose skeleton stamps trail their record times by more
    than the stream's window (``translate_bag`` then takes the whole-bag path)."""

    def __init__(self, bag, spec: HandSpec, control_rate_hz: float, chunk_steps: int = TRANSLATE_CHUNK_STEPS, *,
                 retarget_config=None, fsr_calibration=None):
        self.bag, self.spec, self.chunk_steps = Path(bag), spec, int(chunk_steps)
        if self.chunk_steps < 1:
            raise ValueError(f"chunk_steps must be >= 1, got {chunk_steps}")
        config, calibration = _human_bag_inputs(self.bag, spec, retarget_config, fsr_calibration)
        self.stream = HumanReferenceStream(spec, config, calibration, control_rate_hz=control_rate_hz)

    @property
    def dropped_skeletons(self) -> int:
        return self.stream.dropped_skeletons

    @property
    def held_ticks(self) -> int:
        return self.stream.held_ticks

    def _stacked(self, rows):
        return (np.array([t for t, _, _ in rows], dtype=np.int64), np.stack([q for _, q, _ in rows]),
                np.stack([f for _, _, f in rows]))

    def __iter__(self):
        kinds = {SKELETON: SKELETON_EVENT, FSR: FSR_EVENT}
        ticks: list = []
        try:
            for kind, record_ns, time_ns, value in iter_human_bag(self.bag, self.spec):
                ticks.extend(self.stream.push(kinds[kind], record_ns, time_ns, value))
                while len(ticks) >= self.chunk_steps:
                    yield self._stacked(ticks[:self.chunk_steps])
                    del ticks[:self.chunk_steps]
            ticks.extend(self.stream.finish())
        except StreamOutOfOrder:   # a ValueError too, but one translate_bag answers by reading the bag whole
            raise
        except ValueError as err:
            raise BagError(f"bag {self.bag}: {err}") from None
        if not self.stream.ticks:
            raise BagError(f"bag {self.bag}: no control tick has both a retargeted glove frame and an FSR force")
        for lo in range(0, len(ticks), self.chunk_steps):
            yield self._stacked(ticks[lo:lo + self.chunk_steps])


def _replace_dir(temporary: Path, out: Path, marker: str) -> None:
    """Move ``temporary`` to ``out``; an existing ``out`` is replaced only if it holds ``marker``."""
    if out.exists():
        if not (out / marker).exists():
            raise FileExistsError(f"{out} exists and is not a translated bag (no {marker}); refusing to replace it")
        shutil.rmtree(out)
    os.replace(temporary, out)


def translate_bag(bag, out, controller: str, *, scene=None, checkpoint: str | None = None,
                  admittance_gains: str | None = None, metric_force: str = "true", storage: str = "mcap",
                  retarget_config: str | None = None, fsr_calibration: str | None = None,
                  command_delay_steps: int = 0, spec: HandSpec | None = None,
                  chunk_steps: int = TRANSLATE_CHUNK_STEPS) -> dict:
    """Translate one bag offline into a robot bag at ``out``; return its metrics (JSON-ready).

    The bag is a reference bag (q*, F*, e.g. ``reforce make-bag``) or a human bag (glove skeleton and
    FSR counts, e.g. ``reforce make-human-bag``), which is first turned into (q*, F*) as the live graph
    does (``reference_of_human_bag``). ``command_delay_steps``: 0 runs the evaluation's timing (as
    ``reforce eval``), 1 the ROS graph's (a command lands one control period after the reading it answers).
    It streams: the bag is read, retargeted (a human bag: ``HumanBagChunks``), rolled out, written and
    scored ``chunk_steps`` control steps at a time (``translate_stream``), so memory does not grow with
    the bag. A human bag whose skeleton stamps trail their record times by more than a second is
    retargeted whole first instead (``source.streamed`` false), which orders every event exactly.

    The robot bag holds /xhand/joint_states (q), /xhand/fingertip_force (F), /xhand/joint_command
    (q_cmd) and the reference (q*, F*) on the reference's own clock (its start time), header stamps
    equal to log times, plus scene.json and translation.json (metrics, controller, source). Written
    to a temporary folder and renamed into place; a translated bag already at ``out`` is replaced.
    """
    spec = spec or load_hand_spec()
    bag, out = Path(bag), Path(out)
    scene_path = Path(scene) if scene else bag
    scene_description = load_scene(scene_path)
    source = {"kind": "reference"}
    options = controller_options(controller, EvalConfig(data=str(bag), controllers=(controller,),
                                                        checkpoint=checkpoint, admittance_gains=admittance_gains),
                                 scene_description.control_rate_hz)
    rate = scene_description.control_rate_hz
    human = None
    if is_human_bag(bag):
        human = HumanBagChunks(bag, spec, rate, chunk_steps, retarget_config=retarget_config,
                               fsr_calibration=fsr_calibration)
        chunks = human
        source = {"kind": "human", "retarget_config": str(retarget_config or _beside(bag, RETARGET_FILE) or "shipped"),
                  "fsr_calibration": str(fsr_calibration or _beside(bag, FSR_CALIBRATION_FILE))}
    else:
        chunks = reference_bag_chunks(bag, spec, rate, chunk_steps)
    out.parent.mkdir(parents=True, exist_ok=True)
    temporary = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    written = temporary / "bag"

    def run(chunks):
        writer: RobotBagWriter | None = None

        def write_chunk(clock_ns, q_ref, f_ref, trajectory) -> None:
            nonlocal writer
            if writer is None:   # the robot bag starts at the reference's first tick
                writer = RobotBagWriter(written, spec, storage=storage, start_ns=int(clock_ns[0]))
            writer.write((clock_ns - writer.start_ns) / 1e9, trajectory.q_obs, trajectory.q_cmd, trajectory.force,
                         q_ref=q_ref, force_ref=f_ref)

        try:
            return translate_stream(scene_description, chunks, controller, spec, options, metric_force,
                                    command_delay_steps=command_delay_steps, on_chunk=write_chunk)
        finally:
            if writer is not None:
                writer.close()

    try:
        try:
            streamed = run(chunks)
        except StreamOutOfOrder:
            # Skeleton stamps far behind their record times: the whole-bag path orders every event first.
            shutil.rmtree(written, ignore_errors=True)
            human = reference_of_human_bag(bag, spec, rate, retarget_config=retarget_config,
                                           fsr_calibration=fsr_calibration)
            streamed = run(array_chunks(human.clock_ns, human.q_ref, human.force_ref, chunk_steps))
            source["streamed"] = False
        if human is not None:
            source.update(dropped_skeletons=human.dropped_skeletons, held_ticks=human.held_ticks)
            source.setdefault("streamed", True)
        n = streamed.steps
        scene_description.write(written / SCENE_FILE)
        result = {"source_bag": str(bag), "robot_bag": str(out), "controller": controller, "source": source,
                  "metric_force": metric_force, "command_delay_steps": int(command_delay_steps),
                  "control_rate_hz": rate,
                  "steps": int(n), "simulated_s": n / rate,
                  "physics_s": streamed.physics_s, "metrics": streamed.outcome.to_dict(),
                  "checkpoint": options.get("checkpoint"),
                  "metric": "E_F = mean |F - F_ref| over steps and fingertips (N); F_ref: the scene's "
                            "demonstration force (force_true for metric_force 'true')"}
        (written / TRANSLATION_FILE).write_text(json.dumps(result, indent=1) + "\n")
        _replace_dir(written, out, TRANSLATION_FILE)
    finally:
        shutil.rmtree(temporary, ignore_errors=True)
    return result


def _translate_task(task: dict) -> dict:
    """One bag of ``translate_bags`` (a module-level function: it travels to pool and Ray workers)."""
    options = {k: v for k, v in task.items() if k not in ("bag", "out", "controller")}
    return translate_bag(task["bag"], task["out"], task["controller"], **options)


def translate_bags(bags, out_dir, controller: str, parallel=None, progress: bool = True, **options) -> dict:
    """Translate each bag into ``out_dir/<bag name>``, one bag per task on the process pool or Ray
    (``reforce_core.parallel``); returns the per-bag results and the mean E_F (equal weight per bag)."""
    bags = [Path(b) for b in bags]
    names = [b.name for b in bags]
    if len(set(names)) != len(names):
        raise ValueError("two bags share a name; their outputs would collide in the output folder")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tasks = [{"bag": str(b), "out": str(out_dir / b.name), "controller": controller, **options} for b in bags]
    results = map_tasks(_translate_task, tasks, parallel or ParallelConfig(), progress=progress, desc="translate",
                        unit="bag")
    done = [r["metrics"]["e_f"] for r in results if not r["metrics"]["failed"]]
    summary = {"controller": controller, "bags": results,
               "e_f_n": float(sum(done) / len(done)) if done else float("nan"),
               "sim_failed": sum(r["metrics"]["failed"] for r in results)}
    (out_dir / "translation_summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    return summary
