"""reforce translate: a reference bag executed closed loop against its scene gives the same E_F as
reforce eval of the same episode, perturbation and controller; the robot bag holds q, F, q_cmd and the
reference with real stamps; a folder of bags runs one bag per task."""
from __future__ import annotations

import json

import numpy as np
import pytest

from reforce_core.data.generator import GeneratorConfig, generate_episode
from reforce_core.data.storage import write_dataset
from reforce_core.evaluation.evaluate import EvalConfig, evaluate
from reforce_core.parallel import ParallelConfig
from reforce_msgs_py.bags import iter_bag_messages, read_reference_bag
from reforce_msgs_py.topics import DEFAULT_TOPICS
from reforce_ros.bag_pipeline import translate_bag, translate_bags
from reforce_ros.cli import main
from reforce_ros.demo import make_bag

EPISODE, SEED, PERTURBATION = 45, 0, "joint_offset"


@pytest.fixture(scope="module")
def episode_and_bag(tmp_path_factory, spec):
    root = tmp_path_factory.mktemp("translate")
    config = GeneratorConfig()
    record = generate_episode(config, EPISODE, SEED, spec)
    data = root / "data"
    write_dataset(data, [record], hand_spec=spec, generator_config=config.to_dict(),
                  physics_rate_hz=config.physics_rate_hz, base_seed=SEED)
    bag, _, _ = make_bag(root / "bag", EPISODE, SEED, PERTURBATION, spec=spec)
    return data, bag, root


@pytest.mark.parametrize("controller", ["replay", "admittance", "reforce"])
def test_translate_gives_the_e_f_of_reforce_eval(episode_and_bag, spec, controller):
    data, bag, root = episode_and_bag
    results = evaluate(EvalConfig(data=str(data), controllers=(controller,), split="test", episodes=1,
                                  suite=PERTURBATION, seed=SEED), progress=False)
    (outcome,) = results["outcomes"]
    assert outcome["episode_index"] == EPISODE and outcome["perturbation"] == PERTURBATION
    translated = translate_bag(bag, root / f"robot_{controller}", controller, spec=spec)
    metrics = translated["metrics"]
    # F* travels as float32 on the wire: the only difference between the two paths.
    assert metrics["e_f"] == pytest.approx(outcome["e_f"], rel=1e-3, abs=1e-4)
    assert metrics["held"] == outcome["held"] and metrics["success"] == outcome["success"]
    if controller == "replay":   # replay ignores F*: the very same rollout (F_ref kept to 1e-6 N in scene.json)
        assert metrics["e_f"] == pytest.approx(outcome["e_f"], abs=2e-6)


def test_robot_bag_contents_and_stamps(episode_and_bag, spec):
    _, bag, root = episode_and_bag
    out = root / "robot_bag"
    result = translate_bag(bag, out, "replay", spec=spec)
    reference = read_reference_bag(bag, spec)
    messages = list(iter_bag_messages(out))
    topics = DEFAULT_TOPICS
    by_topic = {t: [m for m in messages if m.topic == t] for t in (
        topics.xhand_joint_states, topics.xhand_fingertip_force, topics.xhand_joint_command,
        topics.reference_joint_states, topics.reference_fingertip_force)}
    assert all(len(v) == result["steps"] == len(reference.times_s) for v in by_topic.values())
    first = by_topic[topics.xhand_joint_states][0]
    assert first.timestamp_ns == reference.start_ns
    for topic in (topics.xhand_joint_states, topics.xhand_joint_command, topics.reference_joint_states):
        for m in by_topic[topic]:
            assert m.msg.header.stamp.sec * 10**9 + m.msg.header.stamp.nanosec == m.timestamp_ns
    q_ref = np.stack([m.msg.position for m in by_topic[topics.reference_joint_states]])
    np.testing.assert_array_equal(q_ref, reference.q_ref)
    # Replay commands the reference itself.
    np.testing.assert_allclose(np.stack([m.msg.position for m in by_topic[topics.xhand_joint_command]]),
                               spec.clip(reference.q_ref))
    saved = json.loads((out / "translation.json").read_text())
    assert saved["metrics"]["e_f"] == result["metrics"]["e_f"] and (out / "scene.json").is_file()
    # A re-run replaces the translated bag; a foreign folder is refused.
    translate_bag(bag, out, "replay", spec=spec)
    (root / "foreign").mkdir(exist_ok=True)
    with pytest.raises(FileExistsError):
        translate_bag(bag, root / "foreign", "replay", spec=spec)


def test_a_folder_of_bags_on_the_pool_and_the_cli(episode_and_bag, spec, tmp_path, capsys):
    _, bag, _ = episode_and_bag
    folder = tmp_path / "bags"
    folder.mkdir()
    import shutil

    for name in ("a", "b"):
        shutil.copytree(bag, folder / name)
    summary = translate_bags([folder / "a", folder / "b"], tmp_path / "out", "replay",
                             ParallelConfig(workers=2), progress=False)
    e_f = [r["metrics"]["e_f"] for r in summary["bags"]]
    assert e_f[0] == e_f[1] == pytest.approx(summary["e_f_n"])
    assert main(["translate", str(folder), "--out", str(tmp_path / "cli"), "--controller", "replay",
                 "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "E_F" in text and (tmp_path / "cli" / "a" / "metadata.yaml").is_file()
    assert main(["translate", str(bag), "--out", str(tmp_path / "one"), "--controller", "nope"]) == 2


def test_command_delay_shifts_the_commands_by_whole_steps(episode_and_bag, spec):
    from reforce_core.evaluation.translate import translate
    from reforce_core.sim.scene_file import load_scene
    from reforce_ros.bag_pipeline import resample_reference

    _, bag, _ = episode_and_bag
    scene = load_scene(bag)
    _, q_ref, f_ref = resample_reference(read_reference_bag(bag, spec), scene.control_rate_hz)
    _, now, _ = translate(scene, q_ref, f_ref, "replay", spec)
    _, late, _ = translate(scene, q_ref, f_ref, "replay", spec, command_delay_steps=2)
    np.testing.assert_array_equal(late.q_cmd[2:], now.q_cmd[:-2])
    np.testing.assert_array_equal(late.q_cmd[:2], np.stack([scene.initial_q(spec)] * 2))
    with pytest.raises(ValueError, match="delay_steps"):
        translate(scene, q_ref, f_ref, "replay", spec, command_delay_steps=-1)


def test_a_folder_of_bags_on_ray(episode_and_bag, tmp_path):
    _, bag, _ = episode_and_bag
    import shutil

    for name in ("a", "b"):
        shutil.copytree(bag, tmp_path / "bags" / name)
    summary = translate_bags([tmp_path / "bags" / "a", tmp_path / "bags" / "b"], tmp_path / "out", "replay",
                             ParallelConfig(backend="ray", workers=2), progress=False)
    assert [r["robot_bag"] for r in summary["bags"]] == [str(tmp_path / "out" / n) for n in ("a", "b")]
    assert summary["bags"][0]["metrics"]["e_f"] == summary["bags"][1]["metrics"]["e_f"]
