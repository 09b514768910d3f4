"""The shipped bags and `reforce make-bag`: readable, small, with a scene file that re-creates the world."""
from __future__ import annotations

import numpy as np

from reforce_core.sim.scene_file import SCENE_FILE, load_scene
from reforce_ros.demo import make_bag
from reforce_core.data.reference import future_mean_reference
from reforce_core.hand import load_hand_spec
from reforce_core.paths import bags_dir
from reforce_msgs_py.bags import read_reference_bag


def test_shipped_bags_are_small_readable_and_have_a_scene():
    spec = load_hand_spec()
    bags = [p for p in bags_dir().iterdir() if p.is_dir()]
    assert len(bags) >= 1
    for bag in bags:
        size = sum(f.stat().st_size for f in bag.rglob("*") if f.is_file())
        assert size < 1_000_000, f"{bag} is {size} bytes"
        track = read_reference_bag(bag, spec)
        scene = load_scene(bag)
        assert scene.hand == spec.name
        assert scene.demo_force_n.shape == (len(track.times_s), spec.n_fingers)
        assert np.allclose(np.diff(track.times_s), 1.0 / scene.control_rate_hz)
        # Several fingers in contact and the object released during the episode.
        assert np.sum(scene.demo_force_n.max(axis=0) > 0.3) >= 3
        assert 0 < scene.release_support_after_s < track.times_s[-1]
        sim = scene.build_sim(spec)
        assert np.allclose(sim.q_obs(), scene.initial_q(spec))


def test_make_bag_writes_the_future_window_reference(tmp_path):
    spec = load_hand_spec()
    out, scene, record = make_bag(tmp_path / "bag", episode_index=46, episode_seed=0, storage="sqlite3", spec=spec)
    track = read_reference_bag(out, spec)
    assert (out / SCENE_FILE).is_file()
    assert np.allclose(track.q_ref, future_mean_reference(record.q_cmd, 16), atol=1e-9)
    assert np.allclose(track.force_ref, future_mean_reference(record.force, 16), atol=1e-5)   # float32 on the wire
    again = load_scene(out)
    assert again.object_params() == scene.object_params()
    assert again.release_support_after_s == scene.release_support_after_s
    assert np.allclose(again.demo_force_n, record.force, atol=1e-6)
    assert again.palm_lift_m(again.release_support_after_s + 10.0) == again.palm_lift_height_m
