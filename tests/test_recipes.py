"""Recipe files: extends, dotted overrides, clear errors; the shipped chain's recipes are the shipped model's."""
from __future__ import annotations

from pathlib import Path

import pytest

from reforce_core.recipes import RecipeError, apply_overrides, load_recipe, merge, parse_override

RECIPES = Path(__file__).resolve().parents[1] / "config" / "recipes" / "default_model"
TRAINING_STAGES = ("behaviour_cloning", "dagger_round_1", "dagger_round_2")
# In the order the last stage lists their samples: each round on data/sim_v3, then on data/sim_v3_fast_close.
ROLLOUT_STAGES = ("dagger_round_1_rollouts", "dagger_round_1_rollouts_fast_close", "dagger_round_2_rollouts",
                  "dagger_round_2_rollouts_fast_close")
TRAINING_DATA = ["data/sim_v3", "data/sim_v3_fast_close"]


def test_merge_extends_and_overrides(tmp_path):
    assert merge({"a": {"b": 1, "c": 2}, "d": [1]}, {"a": {"b": 3}, "d": [2]}) == {"a": {"b": 3, "c": 2}, "d": [2]}
    (tmp_path / "base.yaml").write_text("train:\n  seed: 0\n  samples: {mixture: [0.7, 0.2, 0.1]}\nout: a\n")
    (tmp_path / "child.yaml").write_text("extends: base.yaml\ntrain:\n  seed: 1\nout: b\n")
    recipe = load_recipe(tmp_path / "child.yaml")
    assert recipe == {"train": {"seed": 1, "samples": {"mixture": [0.7, 0.2, 0.1]}}, "out": "b"}
    changed = apply_overrides(recipe, ["train.samples.mixture=[0.5, 0.4, 0.1]", "train.lr_schedule=cosine",
                                       "data=/x", "train.closed_loop_samples=null"])
    assert changed["train"]["samples"]["mixture"] == [0.5, 0.4, 0.1] and changed["train"]["lr_schedule"] == "cosine"
    assert changed["data"] == "/x" and changed["train"]["closed_loop_samples"] is None
    assert recipe["train"]["samples"]["mixture"] == [0.7, 0.2, 0.1]      # the loaded recipe is not changed
    assert parse_override("a.b=1.5") == (["a", "b"], 1.5)


def test_malformed_recipes_and_overrides_name_what_is_wrong(tmp_path):
    (tmp_path / "loop.yaml").write_text("extends: loop.yaml\n")
    with pytest.raises(RecipeError, match="extends itself"):
        load_recipe(tmp_path / "loop.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n")
    with pytest.raises(RecipeError, match="must hold a mapping"):
        load_recipe(tmp_path / "list.yaml")
    (tmp_path / "bad.yaml").write_text("train: [\n")
    with pytest.raises(RecipeError, match="not valid YAML"):
        load_recipe(tmp_path / "bad.yaml")
    with pytest.raises(RecipeError, match="cannot read recipe"):
        load_recipe(tmp_path / "absent.yaml")
    for text in ("train.seed", "=1", "a..b=1"):
        with pytest.raises(RecipeError, match="dotted.key=value"):
            parse_override(text)
    with pytest.raises(RecipeError, match="'train.seed' is a value"):
        apply_overrides({"train": {"seed": 1}}, ["train.seed.x=2"])


def test_every_shipped_recipe_loads_and_validates():
    from reforce_core.evaluation.closed_loop_samples import load_closed_loop_recipe
    from reforce_core.tracker.recipe import load_train_recipe

    assert sorted(p.stem for p in RECIPES.glob("*.yaml")) == sorted(TRAINING_STAGES + ROLLOUT_STAGES)
    for stage in TRAINING_STAGES:
        recipe = load_train_recipe(RECIPES / f"{stage}.yaml")
        assert recipe.data == TRAINING_DATA and recipe.out == f"runs/{stage}"
    for stage in ROLLOUT_STAGES:
        config, out = load_closed_loop_recipe(RECIPES / f"{stage}.yaml")
        assert out == Path(f"data/closed_loop/{stage.replace('_rollouts', '')}.npz")
        assert config.data in TRAINING_DATA and config.episodes == 1500 and config.expert.force_target == "reference"


def test_the_last_stage_is_the_shipped_models_training_configuration():
    """models/reforce_default.pt records the configuration it was trained with; the recipe of the
    chain's last stage gives the same one (only the closed-loop sample files are named by stage)."""
    from reforce_core.controllers.registry import default_checkpoint_path
    from reforce_core.tracker.checkpoint import load_checkpoint
    from reforce_core.tracker.config import TrainConfig
    from reforce_core.tracker.recipe import load_train_recipe

    payload = load_checkpoint(default_checkpoint_path())
    shipped = TrainConfig.from_dict(payload["training_config"]).to_dict()
    recipe = load_train_recipe(RECIPES / "dagger_round_2.yaml").train.to_dict()
    assert len(shipped.pop("closed_loop_samples")) == len(recipe.pop("closed_loop_samples")) == len(ROLLOUT_STAGES)
    assert recipe == shipped
    assert payload["input_variant"] == "error_features"
    assert [d["path"] for d in payload["dataset_summary"]["datasets"]] == TRAINING_DATA
    # And its DAgger rounds were made as the rollout recipes say.
    from reforce_core.evaluation.closed_loop_samples import load_closed_loop_recipe

    for made, stage in zip(payload["dataset_summary"]["closed_loop_samples"], ROLLOUT_STAGES):
        config, _ = load_closed_loop_recipe(RECIPES / f"{stage}.yaml")
        assert (made["seed"], made["episodes_requested"], made["suite"], made["data"]) == (
            config.seed, config.episodes, config.suite, config.data)
        assert made["expert"] == {"gain_scale": config.expert.gain_scale, "force_target": config.expert.force_target,
                                  "excess_gain_scale": config.expert.excess_gain_scale,
                                  "max_step_rad": config.expert.max_step_rad}
        assert made["label_timing"] == payload["training_config"]["samples"]["label_timing"]
