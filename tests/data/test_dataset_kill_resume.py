"""A ``reforce gen-data`` run killed with SIGKILL resumes to the full, undamaged dataset."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from dataset_test_helpers import SHORT_CONFIG, assert_same_dataset, short_config

from reforce_core.data.runner import generate_dataset
from reforce_core.data.storage import DatasetReader, shard_count, sidecar_file_name

REPO_ROOT = Path(__file__).resolve().parents[2]
EPISODES = 48
SHARD_SIZE = 4
SEED = 11


def _gen_data_command(out: Path, config_path: Path) -> list[str]:
    return [sys.executable, "-m", "reforce_core.cli", "gen-data", "--episodes", str(EPISODES), "--out", str(out),
            "--workers", "2", "--seed", str(SEED), "--shard-size", str(SHARD_SIZE), "--config", str(config_path),
            "--quiet"]


def _committed_shards(out: Path) -> int:
    shards = out / "shards"
    return sum((shards / sidecar_file_name(k)).exists() for k in range(shard_count(EPISODES, SHARD_SIZE)))


def test_killed_generation_resumes_to_identical_dataset(tmp_path):
    config_path = tmp_path / "config.json"
    config_path.write_text(json.dumps(SHORT_CONFIG))
    out = tmp_path / "killed"
    # Own process group, so SIGKILL reaches the pool workers too (only the processes this test started).
    process = subprocess.Popen(_gen_data_command(out, config_path), cwd=REPO_ROOT, start_new_session=True,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 300
        while _committed_shards(out) == 0:
            assert process.poll() is None, f"gen-data ended early: {process.communicate()[1].decode()[-2000:]}"
            assert time.monotonic() < deadline, "no shard was written within 300 s"
            time.sleep(0.01)
    finally:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
    assert process.returncode == -signal.SIGKILL
    committed = _committed_shards(out)
    planned = shard_count(EPISODES, SHARD_SIZE)
    assert 1 <= committed < planned, f"the run was not interrupted midway ({committed} of {planned} shards)"

    # What the killed run left is readable and undamaged.
    partial = DatasetReader(out)
    assert not partial.summary()["complete"]
    for record in partial.iter_episodes():
        record.validate(partial.hand_spec.n_joints, partial.hand_spec.n_fingers)

    # Same command again: it continues, keeping the committed shards.
    rerun = subprocess.run(_gen_data_command(out, config_path), cwd=REPO_ROOT, capture_output=True, text=True,
                           timeout=600)
    assert rerun.returncode == 0, rerun.stderr[-2000:]
    assert f"{planned - committed} shards written, {committed} skipped" in rerun.stdout, rerun.stdout
    resumed = DatasetReader(out)
    assert resumed.summary()["complete"] and resumed.incomplete_shards == []
    assert resumed.episode_indices() == list(range(EPISODES))
    assert not any(p.name.endswith(".tmp") for p in (out / "shards").iterdir())

    # Identical to an uninterrupted run with the same settings.
    uninterrupted = tmp_path / "uninterrupted"
    generate_dataset(uninterrupted, episodes=EPISODES, base_seed=SEED, config=short_config(), workers=1,
                     shard_size=SHARD_SIZE, progress=False)
    assert_same_dataset(out, uninterrupted)


def test_pool_workers_exit_when_the_parent_is_killed(tmp_path):
    import psutil

    script = ("from reforce_core.data.runner import generate_dataset\n"
              "from dataset_test_helpers import short_config\n"
              f"generate_dataset({str(tmp_path / 'ds')!r}, 400, config=short_config(), workers=2, shard_size=4, "
              "progress=False)\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(__file__).parent), str(REPO_ROOT)]))
    process = subprocess.Popen([sys.executable, "-c", script], cwd=REPO_ROOT, env=env, start_new_session=True)
    workers = []
    try:
        deadline = time.monotonic() + 300
        while not (tmp_path / "ds" / "shards" / sidecar_file_name(0)).exists():
            assert process.poll() is None and time.monotonic() < deadline, "the run did not start"
            time.sleep(0.01)
        workers = [p for p in psutil.Process(process.pid).children() if "spawn_main" in " ".join(p.cmdline())]
        assert len(workers) == 2
        process.kill()          # SIGKILL to the parent only
        process.wait()
        _, alive = psutil.wait_procs(workers, timeout=30)
        assert not alive, f"pool workers outlived their killed parent: {[p.pid for p in alive]}"
    finally:
        for worker in workers:
            if worker.is_running():
                worker.kill()
        if process.poll() is None:
            process.kill()
            process.wait()
