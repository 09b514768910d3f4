"""The learned-reference tasks: thresholds, completion rules and demonstration generation."""
import numpy as np
import pytest

from reforce_core.data.storage import DatasetReader
from reforce_core.evaluation.cli import _make_task_demos
from reforce_core.evaluation.tasks import (
    TASKS,
    generate_task_demos,
    item_hold_result,
    simulate_task_demo,
    task_completed,
    task_spec,
)


def test_tasks_carry_the_papers_thresholds():
    assert task_spec("paper_cup").force_threshold_n == 1.0
    assert task_spec("tongs").force_threshold_n == 3.0
    assert task_spec("tongs").has_item and not task_spec("paper_cup").has_item
    assert TASKS["tongs"].generator_config().object_families == ("tongs",)
    with pytest.raises(ValueError, match="valid tasks: paper_cup, tongs"):
        task_spec("cup")


def test_tongs_completion_needs_the_item_held_too():
    rate, n = 100.0, 100
    timeline = {"squeeze_end": 0.2, "hold_end": 0.8}
    palm = np.zeros((n, 7))
    palm[:, 2] = np.linspace(0.0, 0.02, n)          # the palm lifts 2 cm
    tongs = palm.copy()
    tongs[:, 0] += 0.05
    item_with_palm = tongs[:, :3].copy()
    item_dropped = item_with_palm.copy()
    item_dropped[:, 2] -= np.linspace(0.0, 0.5, n)  # falls away
    assert item_hold_result(item_with_palm, palm, timeline, rate)["held"]
    assert not item_hold_result(item_dropped, palm, timeline, rate)["held"]
    done, details = task_completed(task_spec("tongs"), tongs, palm, item_dropped, timeline, rate)
    assert details["object_held"] and not details["item_held"] and not done
    assert task_completed(task_spec("tongs"), tongs, palm, item_with_palm, timeline, rate)[0]
    assert task_completed(task_spec("paper_cup"), tongs, palm, None, timeline, rate)[0]


def test_generated_tongs_demos_are_force_safe_successes(hand_spec):
    records, summary = generate_task_demos(task_spec("tongs"), 2, hand_spec, base_seed=0, progress=False)
    assert [r.episode_index for r in records] == [0, 1]
    for r in records:
        assert r.params["task"] == "tongs"
        assert r.force_true.max() < 3.0
        assert (r.force_true > 0.05).any(axis=0).sum() >= 3
    _, outcome = simulate_task_demo(task_spec("tongs"), records[1].params["source_episode_index"], 0, hand_spec)
    assert outcome["force_safe_success"] and outcome["item_held"]
    assert summary["kept"] == 2 and summary["attempts"] >= 2


def test_make_task_demos_writes_a_dataset_train_act_reads(tmp_path):
    class Args:
        task, demos, out, seed, quiet = "paper_cup", 2, str(tmp_path / "cup"), 0, True
    assert _make_task_demos(Args()) == 0
    reader = DatasetReader(tmp_path / "cup")
    assert len(reader) == 2
    assert reader.meta["task"] == "paper_cup"
