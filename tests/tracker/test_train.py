"""Training: it learns, it is reproducible, it resumes exactly, and `reforce train` reads a dataset folder."""
from __future__ import annotations

import json

import pytest
import torch
from tracker_synthetic import synthetic_records, tiny_config

from reforce_core.cli import main as reforce_main
from reforce_core.data.storage import DatasetReader, write_dataset
from reforce_core.tracker.checkpoint import load_checkpoint
from reforce_core.tracker.config import PolicyConfig
from reforce_core.tracker.runtime import ReForceTracker
from reforce_core.tracker.train import train_tracker

torch.set_num_threads(1)


def same_weights(a, b) -> bool:
    sa, sb = load_checkpoint(a)["state_dict"], load_checkpoint(b)["state_dict"]
    return sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


def test_short_training_lowers_the_validation_loss(tiny_source, tmp_path):
    result = train_tracker(tiny_source, tmp_path / "run", tiny_config(epochs=3, steps_per_epoch=25, batch_size=128),
                           progress=False)
    history = result.history
    assert history["val_loss"][-1] < 0.5 * history["initial_val_loss"], history
    assert (tmp_path / "run" / "loss.png").stat().st_size > 1000
    assert sorted(p.name for p in (tmp_path / "run" / "checkpoints").iterdir()) == [
        "epoch_001.pt", "epoch_002.pt", "epoch_003.pt"]
    assert json.loads((tmp_path / "run" / "history.json").read_text())["val_loss"] == history["val_loss"]


def test_same_seed_same_weights_and_resume_matches_an_uninterrupted_run(tiny_source, tiny_run, tmp_path):
    again = train_tracker(tiny_source, tmp_path / "again", tiny_config(), progress=False)
    assert same_weights(again.final_checkpoint, tiny_run.final_checkpoint)
    other_seed = train_tracker(tiny_source, tmp_path / "seed1", tiny_config(seed=1), progress=False)
    assert not same_weights(other_seed.final_checkpoint, tiny_run.final_checkpoint)
    # Interrupted after epoch 1, then resumed to 2 epochs.
    train_tracker(tiny_source, tmp_path / "split", tiny_config(epochs=1), progress=False)
    with pytest.raises(ValueError, match="--resume"):
        train_tracker(tiny_source, tmp_path / "split", tiny_config(), progress=False)
    with pytest.raises(ValueError, match="batch_size"):
        train_tracker(tiny_source, tmp_path / "split", tiny_config(batch_size=32), resume=True, progress=False)
    resumed = train_tracker(tiny_source, tmp_path / "split", tiny_config(), resume=True, progress=False)
    assert same_weights(resumed.final_checkpoint, tiny_run.final_checkpoint)
    assert resumed.history["val_loss"] == pytest.approx(tiny_run.history["val_loss"], rel=1e-12)
    with pytest.raises(ValueError, match="no epoch checkpoint"):
        train_tracker(tiny_source, tmp_path / "fresh", tiny_config(), resume=True, progress=False)


def test_cosine_schedule_decays_to_zero_and_resumes_exactly(tiny_source, tmp_path):
    import shutil

    from reforce_core.tracker.config import TrackerConfigError, TrainConfig

    config = TrainConfig(epochs=2, steps_per_epoch=50, learning_rate=1e-3, lr_schedule="cosine")
    assert config.learning_rate_at(0) == pytest.approx(1e-3)
    assert config.learning_rate_at(50) == pytest.approx(0.5e-3)
    assert config.learning_rate_at(100) == pytest.approx(0.0, abs=1e-12)
    assert TrainConfig(lr_schedule="constant").learning_rate_at(9999) == pytest.approx(1e-3)
    with pytest.raises(TrackerConfigError, match="lr_schedule"):
        TrainConfig(lr_schedule="step")
    cosine = tiny_config(lr_schedule="cosine")
    full = train_tracker(tiny_source, tmp_path / "full", cosine, progress=False)
    constant = train_tracker(tiny_source, tmp_path / "constant", tiny_config(), progress=False)
    assert not same_weights(full.final_checkpoint, constant.final_checkpoint)
    # Killed during epoch 2: only epoch 1's checkpoint is left; --resume finishes the same schedule.
    shutil.copytree(tmp_path / "full", tmp_path / "killed")
    (tmp_path / "killed" / "checkpoints" / "epoch_002.pt").unlink()
    (tmp_path / "killed" / "tracker.pt").unlink()
    resumed = train_tracker(tiny_source, tmp_path / "killed", cosine, resume=True, progress=False)
    assert same_weights(resumed.final_checkpoint, full.final_checkpoint)


def test_input_variant_changes_the_model_input(tiny_source, tmp_path, hand_spec):
    config = tiny_config(epochs=1, steps_per_epoch=2, policy=PolicyConfig(input_variant="state_force_target"))
    result = train_tracker(tiny_source, tmp_path / "variant", config, progress=False)
    tracker = ReForceTracker.from_checkpoint(result.final_checkpoint, hand_spec)
    assert tracker.input_variant == "state_force_target"
    assert tracker.policy.input_dim == hand_spec.n_joints + 2 * hand_spec.n_fingers


def test_reforce_train_reads_a_recipe_with_overrides(hand_spec, tmp_path, capsys):
    records = synthetic_records(hand_spec, 20, n_steps=25)
    records[3].failed = True
    write_dataset(tmp_path / "data", records, shard_size=8, hand_spec=hand_spec)
    assert len(DatasetReader(tmp_path / "data")) == 20
    base = tmp_path / "base.yaml"
    base.write_text("train:\n  batch_size: 32\n  shuffle_buffer_samples: 300\n  samples:\n"
                    "    mixture: [0.5, 0.3, 0.2]\n")
    recipe = tmp_path / "recipe.yaml"
    recipe.write_text(f"extends: base.yaml\ndata: {tmp_path / 'data'}\nout: {tmp_path / 'run'}\n"
                      "train:\n  epochs: 1\n  steps_per_epoch: 3\n  policy: {input_variant: pose_reference}\n")
    argv = ["train", "--config", str(recipe), "--set", "train.seed=2", "--quiet"]
    assert reforce_main(argv) == 0
    assert "tracker.pt" in capsys.readouterr().out
    payload = load_checkpoint(tmp_path / "run" / "tracker.pt")
    assert payload["training_config"]["samples"]["mixture"] == [0.5, 0.3, 0.2]
    assert payload["training_config"]["batch_size"] == 32 and payload["training_config"]["steps_per_epoch"] == 3
    assert payload["training_config"]["seed"] == 2 and payload["input_variant"] == "pose_reference"
    assert payload["dataset_summary"]["episodes"] == 20 and payload["dataset_summary"]["failed"] == 1
    # Resume to a second epoch through the CLI.
    assert reforce_main(argv + ["--set", "train.epochs=2", "--resume"]) == 0
    assert load_checkpoint(tmp_path / "run" / "tracker.pt")["epoch"] == 2
    # A user error is one line and exit status 2.
    assert reforce_main(["train", "--data", str(tmp_path / "absent"), "--out", str(tmp_path / "x")]) == 2
    assert reforce_main(["train", "--config", str(recipe), "--out", str(tmp_path / "y"),
                         "--set", "train.samples.mixture=[0.5,0.5]"]) == 2
    assert "base, stall, drift" in capsys.readouterr().err
    assert reforce_main(["train", "--config", str(recipe), "--set", "train.sampels.mixture=[1,0,0]"]) == 2
    assert "unknown fields sampels" in capsys.readouterr().err
    assert reforce_main(["train", "--config", str(recipe), "--set", "seed"]) == 2
    assert "dotted.key=value" in capsys.readouterr().err
    assert reforce_main(["train", "--out", str(tmp_path / "z")]) == 2
    assert "--data" in capsys.readouterr().err


def test_the_recipe_path_gives_the_weights_of_the_same_explicit_config(tiny_source, tmp_path):
    """A recipe file (with extends and an override) trains exactly the run its explicit TrainConfig does."""
    from reforce_core.tracker.config import SampleConfig, TrainConfig
    from reforce_core.tracker.recipe import load_train_recipe

    (tmp_path / "base.yaml").write_text(
        "train:\n  samples:\n    mixture: [0.5, 0.4, 0.1]\n    stall_offset_max_rad: 0.2\n"
        "    force_dropout_prob: 0.0\n    label_timing: response\n")
    (tmp_path / "stage.yaml").write_text(
        "extends: base.yaml\ntrain:\n  epochs: 1\n  steps_per_epoch: 4\n  batch_size: 64\n"
        "  shuffle_buffer_samples: 400\n  lr_schedule: cosine\n")
    recipe = load_train_recipe(tmp_path / "stage.yaml", ["train.seed=3"])
    explicit = TrainConfig(epochs=1, steps_per_epoch=4, batch_size=64, shuffle_buffer_samples=400, seed=3,
                           lr_schedule="cosine",
                           samples=SampleConfig(mixture=(0.5, 0.4, 0.1), stall_offset_max_rad=0.2,
                                                force_dropout_prob=0.0, label_timing="response"))
    assert recipe.train == explicit
    from_recipe = train_tracker(tiny_source, tmp_path / "recipe_run", recipe.train, progress=False)
    from_config = train_tracker(tiny_source, tmp_path / "config_run", explicit, progress=False)
    assert same_weights(from_recipe.final_checkpoint, from_config.final_checkpoint)


def test_reforce_train_reads_two_dataset_folders_as_one_source(hand_spec, tmp_path, capsys):
    write_dataset(tmp_path / "a", synthetic_records(hand_spec, 12, n_steps=25), shard_size=8, hand_spec=hand_spec)
    write_dataset(tmp_path / "b", synthetic_records(hand_spec, 8, n_steps=25), shard_size=8, hand_spec=hand_spec)
    recipe = tmp_path / "recipe.yaml"
    recipe.write_text(f"data: [{tmp_path / 'a'}, {tmp_path / 'b'}]\nout: {tmp_path / 'run'}\n"
                      "train:\n  epochs: 1\n  steps_per_epoch: 2\n  batch_size: 32\n  shuffle_buffer_samples: 300\n")
    assert reforce_main(["train", "--config", str(recipe), "--quiet"]) == 0
    summary = load_checkpoint(tmp_path / "run" / "tracker.pt")["dataset_summary"]
    assert summary["episodes"] == 20 and [d["episodes"] for d in summary["datasets"]] == [12, 8]
    assert reforce_main(["train", "--data", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "cli"),
                         "--set", "train.epochs=1", "--set", "train.steps_per_epoch=1", "--quiet"]) == 0
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"data: []\nout: {tmp_path / 'x'}\n")
    assert reforce_main(["train", "--config", str(bad)]) == 2
    assert "non-empty list of folders" in capsys.readouterr().err
