"""inspect_dataset: statistics checked against hand-made forces, and the PNG."""
from __future__ import annotations

import numpy as np
import pytest
from dataset_test_helpers import synthetic_episode

from reforce_core.data.inspect import CONTACT_THRESHOLD_N, FORCE_BIN_N, inspect_dataset
from reforce_core.data.storage import DatasetError, DatasetWriter, build_meta, write_dataset
from reforce_core.hand import load_hand_spec


def _episode(index, force_true, failed=False):
    record = synthetic_episode(index, n_steps=force_true.shape[0], failed=failed)
    record.force_true = force_true
    record.force = force_true + 0.5
    return record


def test_statistics_match_hand_computed_values(tmp_path):
    spec = load_hand_spec()
    n_steps, fingers = 10, spec.n_fingers
    # Episode 0: finger 0 presses 2 N on every frame, the others never touch.
    a = np.zeros((n_steps, fingers))
    a[:, 0] = 2.0
    # Episode 1: every finger touches on the last 4 frames with 1 N, finger 1 also 0.04 N (below threshold) elsewhere.
    b = np.zeros((n_steps, fingers))
    b[-4:, :] = 1.0
    b[:-4, 1] = CONTACT_THRESHOLD_N * 0.8
    # Episode 2 failed: its (huge) forces must not enter the statistics.
    c = np.full((n_steps, fingers), 50.0)
    write_dataset(tmp_path / "ds", [_episode(0, a), _episode(1, b), _episode(2, c, failed=True)], shard_size=2)
    png = tmp_path / "plots" / "episodes.png"
    summary = inspect_dataset(tmp_path / "ds", png, n_plot=3, print_report=False)

    assert summary["episodes"] == 3 and summary["frames"] == 3 * n_steps
    assert summary["failed"]["count"] == 1 and summary["failed"]["first"][0]["episode_index"] == 2
    assert summary["failed"]["first"][0]["reason"].startswith("diverged")
    names = spec.finger_names
    all_true = np.concatenate([a, b])
    for f, name in enumerate(names):
        stats = summary["force_true"][name]
        assert stats["mean"] == pytest.approx(all_true[:, f].mean())
        assert stats["std"] == pytest.approx(all_true[:, f].std())
        assert stats["max"] == pytest.approx(all_true[:, f].max())
        assert abs(stats["p50"] - np.percentile(all_true[:, f], 50, method="inverted_cdf")) <= FORCE_BIN_N
        assert abs(stats["p95"] - np.percentile(all_true[:, f], 95, method="inverted_cdf")) <= FORCE_BIN_N
        assert summary["force_sensor"][name]["mean"] == pytest.approx(all_true[:, f].mean() + 0.5)
    assert summary["contact_fraction"][names[0]] == pytest.approx((10 + 4) / 20)
    assert summary["contact_fraction"][names[1]] == pytest.approx(4 / 20)
    # (episode, finger) pairs never in contact: episode 0 has fingers-1 of them, episode 1 none.
    assert summary["missing_contact_fraction"] == pytest.approx((fingers - 1) / (2 * fingers))
    assert summary["episodes_many_fingers_missing_fraction"] == pytest.approx(0.5)
    assert summary["splits"][synthetic_episode(2).split]["failed"] == 1
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    assert summary["png"] == str(png)


def test_report_prints_counts_and_forces(tmp_path, capsys):
    write_dataset(tmp_path / "ds", [synthetic_episode(i) for i in range(4)], shard_size=2)
    inspect_dataset(tmp_path / "ds", None)
    out = capsys.readouterr().out
    assert "4 episodes of 4 planned" in out and "p95" in out and "missing contact" in out
    assert "thumb" in out and "(N)" in out


def test_empty_dataset_is_reported(tmp_path):
    meta = build_meta(load_hand_spec(), total_episodes=4, shard_size=2, base_seed=0, generator_config={},
                      control_rate_hz=100.0, physics_rate_hz=None, split_seed=0)
    DatasetWriter(tmp_path / "ds", meta).close()
    with pytest.raises(DatasetError, match="no complete shard"):
        inspect_dataset(tmp_path / "ds")
