"""``reforce gen-data`` / ``reforce inspect-data``: results, and one-line errors a user can act on."""
from __future__ import annotations

import json

import pytest
import yaml
from dataset_test_helpers import SHORT_CONFIG

from reforce_core.cli import main
from reforce_core.data.storage import DatasetReader, shard_file_name


def _error_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err, err
    return err


@pytest.fixture
def yaml_config(tmp_path):
    path = tmp_path / "gen.yaml"
    path.write_text(yaml.safe_dump({k: list(v) if isinstance(v, tuple) else v for k, v in SHORT_CONFIG.items()}))
    return path


def test_gen_data_then_inspect(tmp_path, yaml_config, capsys):
    out = tmp_path / "ds"
    assert main(["gen-data", "--episodes", "4", "--out", str(out), "--seed", "2", "--shard-size", "2",
                 "--config", str(yaml_config), "--quiet"]) == 0
    assert "4 generated" in capsys.readouterr().out
    reader = DatasetReader(out)
    assert reader.episode_indices() == [0, 1, 2, 3] and reader.meta["base_seed"] == 2
    assert reader.meta["generator_config"]["hold_s"] == list(SHORT_CONFIG["hold_s"])
    # Extending without repeating --seed/--config/--shard-size uses the stored ones.
    assert main(["gen-data", "--episodes", "6", "--out", str(out), "--quiet"]) == 0
    assert "2 generated; 1 shards written, 2 skipped" in capsys.readouterr().out
    png = tmp_path / "ds.png"
    assert main(["inspect-data", str(out), "--png", str(png)]) == 0
    report = capsys.readouterr().out
    assert "6 episodes of 6 planned" in report and png.exists()
    assert main(["inspect-data", str(out), "--json", "--plot-episodes", "0"]) == 0
    assert json.loads(capsys.readouterr().out.replace("NaN", "null"))["episodes"] == 6


def test_changed_seed_is_refused_with_the_field(tmp_path, yaml_config, capsys):
    out = tmp_path / "ds"
    assert main(["gen-data", "--episodes", "2", "--out", str(out), "--config", str(yaml_config), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["gen-data", "--episodes", "2", "--out", str(out), "--seed", "9", "--quiet"]) == 2
    assert "base_seed differs (existing: 0, requested: 9)" in _error_line(capsys)


def test_bad_config_is_refused_before_any_work(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({**SHORT_CONFIG, "hold_s": [0.5, 0.1]}))
    out = tmp_path / "ds"
    assert main(["gen-data", "--episodes", "2", "--out", str(out), "--config", str(bad)]) == 2
    assert "'hold_s'" in _error_line(capsys)
    unknown = tmp_path / "unknown.json"
    unknown.write_text(json.dumps({"hold_time": 1}))
    assert main(["gen-data", "--episodes", "2", "--out", str(out), "--config", str(unknown)]) == 2
    assert "hold_time" in _error_line(capsys)
    broken = tmp_path / "broken.yaml"
    broken.write_text("hold_s: [0.1, \n")
    assert main(["gen-data", "--episodes", "2", "--out", str(out), "--config", str(broken)]) == 2
    assert "broken.yaml is not valid yaml" in _error_line(capsys)
    assert main(["gen-data", "--episodes", "0", "--out", str(out)]) == 2
    assert "'episodes' must be" in _error_line(capsys)
    assert not out.exists()


def test_inspect_errors_are_one_line(tmp_path, capsys):
    assert main(["inspect-data", str(tmp_path / "missing")]) == 2
    assert "does not exist" in _error_line(capsys)
    (tmp_path / "foreign").mkdir()
    (tmp_path / "foreign" / "notes.txt").write_text("hello")
    assert main(["inspect-data", str(tmp_path / "foreign")]) == 2
    assert "not a ReForce dataset" in _error_line(capsys)


def test_inspect_truncated_shard_is_one_line(tmp_path, yaml_config, capsys):
    out = tmp_path / "ds"
    assert main(["gen-data", "--episodes", "4", "--out", str(out), "--shard-size", "2", "--config",
                 str(yaml_config), "--quiet"]) == 0
    capsys.readouterr()
    shard = out / "shards" / shard_file_name(1)
    shard.write_bytes(shard.read_bytes()[:1000])
    assert main(["inspect-data", str(out)]) == 2
    line = _error_line(capsys)
    assert shard_file_name(1) in line and "damaged" in line


def test_the_shipped_held_out_config_puts_every_family_in_the_test_split():
    """config/datasets/heldout_test.yaml (the paper-scale evaluation set) changes only the split."""
    from dataclasses import asdict

    from reforce_core.data.cli import load_config_file
    from reforce_core.data.generator import GeneratorConfig
    from reforce_core.data.splits import split_of_family
    from reforce_core.paths import shipped_dir

    config = GeneratorConfig.from_dict(load_config_file(shipped_dir("config") / "datasets" / "heldout_test.yaml"))
    assert {split_of_family(family, config.split_seed, config.split_fractions) for family in range(500)} == {"test"}
    changed = {k for k, v in asdict(config).items() if v != asdict(GeneratorConfig())[k]}
    assert changed == {"split_fractions"}
