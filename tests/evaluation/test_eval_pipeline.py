"""The evaluation pipeline end to end: reproducibility, backends, ReForce, refusals, CLI, tuning, ablation."""
import json

import numpy as np
import pytest

from reforce_core.evaluation.evaluate import EvalConfig, evaluate


def _strip(results):
    return json.dumps({k: results[k] for k in ("controllers", "outcomes", "reforce_over_replay",
                                               "reforce_over_admittance", "demonstration")}, sort_keys=True)


@pytest.fixture(scope="module")
def inline_results(eval_dataset, tiny_checkpoint):
    config = EvalConfig(data=str(eval_dataset), controllers=("replay", "admittance", "reforce"), episodes=3,
                        suite="default", seed=2, checkpoint=str(tiny_checkpoint), chunk_size=2)
    return evaluate(config, progress=False)


def test_results_hold_the_paper_metrics_and_ratios(inline_results, hand_spec):
    r = inline_results
    assert len(r["dataset"]["evaluated_episodes"]) == 3
    assert len(r["outcomes"]) == 9
    for name in ("replay", "admittance", "reforce"):
        s = r["controllers"][name]
        assert s["episodes"] == 3 and set(s["per_finger_e_f_n"]) == set(hand_spec.finger_names)
        done = [o for o in r["outcomes"] if o["controller"] == name and not o["failed"]]
        assert s["e_f_n"] == pytest.approx(np.mean([o["e_f"] for o in done]))
    replay, reforce = r["controllers"]["replay"]["e_f_n"], r["controllers"]["reforce"]["e_f_n"]
    if r["controllers"]["replay"]["sim_failed"] == r["controllers"]["reforce"]["sim_failed"] == 0:
        assert r["reforce_over_replay"] == pytest.approx(reforce / replay)
    assert r["reforce_over_admittance"] is not None
    low, high = r["reforce_over_admittance_ci95"]
    assert low <= r["reforce_over_admittance"] <= high
    # one episode's curves for all three controllers, for the plots
    (curves,) = r["curves"].values()
    assert set(curves) == {"replay", "admittance", "reforce"}
    # the workers' CPU time, per controller and for preparing the chunks once for all of them
    assert set(r["worker_cpu_s"]) == {"prepare", "replay", "admittance", "reforce"}
    assert all(seconds > 0 for seconds in r["worker_cpu_s"].values())


def test_evaluation_is_reproducible_and_the_same_on_process_pool_and_ray(inline_results, eval_dataset, tiny_checkpoint):
    import ray

    common = dict(data=str(eval_dataset), controllers=("replay", "admittance", "reforce"), episodes=3,
                  suite="default", seed=2, checkpoint=str(tiny_checkpoint), chunk_size=2)
    pool = evaluate(EvalConfig(**common, workers=2, backend="process"), progress=False)
    assert _strip(pool) == _strip(inline_results)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        on_ray = evaluate(EvalConfig(**common, workers=2, backend="ray"), progress=False)
    finally:
        ray.shutdown()
    assert _strip(on_ray) == _strip(inline_results)
    other_seed = evaluate(EvalConfig(**{**common, "seed": 3, "controllers": ("replay",)}), progress=False)
    assert [o["perturbation"] for o in other_seed["outcomes"]] != \
        [o["perturbation"] for o in inline_results["outcomes"] if o["controller"] == "replay"] or \
        other_seed["dataset"]["evaluated_episodes"] != inline_results["dataset"]["evaluated_episodes"]


def test_a_checkpoint_for_another_hand_is_refused_before_any_rollout(eval_dataset, tmp_path, hand_spec, monkeypatch):
    import torch

    from reforce_core.evaluation import evaluate as evaluate_module
    from reforce_core.hand.spec import HandSpec, HandSpecMismatch
    from reforce_core.tracker.checkpoint import checkpoint_payload, save_checkpoint

    other = HandSpec.from_dict({**hand_spec.to_dict(), "name": "other_hand"})
    payload = checkpoint_payload(state_dict={"w": torch.zeros(1)}, hand_spec=other,
                                 model_config={"input_variant": "error_features"}, training_config={},
                                 normalization={}, dataset_summary={}, history={}, epoch=0)
    path = save_checkpoint(tmp_path / "other.pt", payload)

    def no_rollouts(*args, **kwargs):
        raise AssertionError("a rollout started")

    monkeypatch.setattr(evaluate_module, "map_tasks", no_rollouts)
    with pytest.raises(HandSpecMismatch, match="other_hand"):
        evaluate(EvalConfig(data=str(eval_dataset), controllers=("replay", "reforce"), episodes=2,
                            checkpoint=str(path)), progress=False)


def test_cli_lists_valid_names_and_writes_json_and_plots(eval_dataset, tmp_path, capsys, monkeypatch):
    from reforce_core import cli

    # Only this area's subcommands: the test must not depend on other areas' modules.
    monkeypatch.setattr(cli, "SUBCOMMAND_MODULES", ("reforce_core.evaluation.cli",))
    main = cli.main

    assert main(["eval", "--data", str(eval_dataset), "--controllers", "replay,pid"]) == 2
    assert "valid controllers: replay, admittance, reforce" in capsys.readouterr().err
    assert main(["eval", "--data", str(eval_dataset), "--suite", "hard"]) == 2
    assert "valid suites: nominal, joint_offset, object_shift, stiffness, sensor, default" in capsys.readouterr().err
    assert main(["eval", "--data", str(eval_dataset), "--split", "holdout"]) == 2
    assert "valid splits: train, val, test" in capsys.readouterr().err
    out = tmp_path / "r.json"
    assert main(["eval", "--data", str(eval_dataset), "--controllers", "replay,admittance", "--episodes", "2",
                 "--suite", "nominal", "--json", str(out), "--plots", str(tmp_path / "plots"),
                 "--onset-plot", str(tmp_path / "onset.png"), "--onset-frames", "5,20", "--error-phases",
                 "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "replay" in printed and "admittance" in printed and "E_F (N)" in printed
    # Where the workers' time went, with the physics' share of each controller's.
    import re
    timing = next(line for line in printed.splitlines() if line.startswith("workers' CPU:"))
    shares = [int(v) for v in re.findall(r"mj_step (\d+) %", timing)]
    assert "prepare" in timing and len(shares) == 2 and all(0 < v <= 100 for v in shares)
    data = json.loads(out.read_text())
    assert "reforce_over_replay" in data and data["reforce_over_replay"] is None   # no reforce in this run
    assert (tmp_path / "plots" / "summary.png").stat().st_size > 1000
    assert len(list((tmp_path / "plots").glob("force_curves_episode_*.png"))) == 1
    # Both active-finger definitions, each with its interval, and the contact-onset curves.
    for name in ("replay", "admittance"):
        summary = data["controllers"][name]
        assert 0 <= summary["mean_active_fingers_time_avg"] <= summary["mean_active_fingers"]
        low, high = summary["ci95"]["e_f_n"]
        assert low <= summary["e_f_n"] <= high
    onset = data["onset"]
    assert set(onset["mean_force_n"]) == {"replay", "admittance", "reference", "force_star"}
    assert len(onset["time_s"]) == 26 and onset["windows"]["reference"] >= 1
    assert (tmp_path / "onset.png").stat().st_size > 1000
    assert "contact onset, mean peak force" in printed and "act.t-avg" in printed
    # The force error by phase of the reference adds up to each controller's episodes' whole error.
    assert "force error summed by phase" in printed
    for name in ("replay", "admittance"):
        by_phase = data["error_phases"][name]
        whole = sum(o["e_f"] * o["n_steps"] * len(o["per_finger_e_f"]) for o in data["outcomes"]
                    if o["controller"] == name and not o["failed"])
        assert sum(p["abs_n"] for p in by_phase.values()) == pytest.approx(whole, rel=1e-9)
        assert sum(p["over_n"] + p["under_n"] for p in by_phase.values()) == pytest.approx(whole, rel=1e-9)


def test_tuning_uses_validation_only_and_writes_loadable_gains(eval_dataset, tmp_path):
    from reforce_core.controllers.admittance_rule import AdmittanceGains
    from reforce_core.evaluation.tuning import TuningConfig, tune_admittance, write_tuning_result

    with pytest.raises(ValueError, match="never on 'test'"):
        TuningConfig(data=str(eval_dataset), split="test")
    result = tune_admittance(TuningConfig(data=str(eval_dataset), episodes=2, trials=2, suite="joint_offset"),
                             progress=False)
    assert len(result["trials"]) == 3 and result["best"]["objective"] == min(t["objective"] for t in result["trials"])
    from reforce_core.data.storage import DatasetReader

    reader = DatasetReader(eval_dataset)
    assert all(reader.episode_info(i)["split"] == "val" for i in result["episode_indices"])
    path = write_tuning_result(result, tmp_path / "gains.json")
    assert AdmittanceGains.load(path) == AdmittanceGains.from_dict(result["gains"])


def test_small_ablation_writes_the_table(eval_dataset, tmp_path):
    from reforce_core.evaluation.ablation import AblationConfig, run_ablation

    config = AblationConfig(data=str(eval_dataset), out_dir=str(tmp_path / "abl"), mixtures="base,both",
                            variants="error_features", seeds="0,1", epochs=1, steps_per_epoch=2, batch_size=32,
                            episodes=2)
    result = run_ablation(config, progress=False)
    md = (tmp_path / "abl" / "ablation.md").read_text()
    assert "| Training distribution | + error features |" in md
    assert "| Base |" in md and "| Base + Both aug. |" in md and "±" in md
    cell = result["cells"]["both/error_features"]
    assert len(cell["values"]) == 2 and cell["std"] == pytest.approx(np.std(cell["values"], ddof=1))


def test_a_resumed_ablation_skips_finished_cells_and_gives_the_uninterrupted_table(eval_dataset, tmp_path,
                                                                                   monkeypatch):
    from reforce_core.evaluation import ablation
    from reforce_core.evaluation.ablation import AblationConfig, run_ablation

    tiny = dict(data=str(eval_dataset), mixtures="base,stall", variants="error_features", seeds="0,1", epochs=1,
                steps_per_epoch=2, batch_size=32, episodes=2)
    whole = run_ablation(AblationConfig(out_dir=str(tmp_path / "whole"), **tiny), progress=False)
    assert whole["cells_run"] == 4 and whole["cells_pending"] == []
    # "Interrupted" after two cells: the first run stops there, the second finishes the grid.
    first = run_ablation(AblationConfig(out_dir=str(tmp_path / "parts"), max_cells=2, **tiny), progress=False)
    assert first["cells_run"] == 2 and len(first["cells_pending"]) == 2 and "(1 of 2 seeds)" in first["markdown"]
    # Seed-major order: the two cells run first are seed 0 of both mixtures, a whole one-seed table.
    assert sorted((r["mixture"], r["seed"]) for r in first["runs"]) == [("base", 0), ("stall", 0)]
    ran = []
    original = ablation.run_cell
    monkeypatch.setattr(ablation, "run_cell", lambda task: ran.append(task["seed"]) or original(task))
    table = tmp_path / "table3.json"
    second = run_ablation(AblationConfig(out_dir=str(tmp_path / "parts"), table_json=str(table), **tiny),
                          progress=False)
    assert second["cells_reused"] == 2 and second["cells_run"] == 2 and ran == [1, 1]
    assert second["markdown"] == whole["markdown"]
    assert [r["e_f_n"] for r in second["runs"]] == [r["e_f_n"] for r in whole["runs"]]
    entries = json.loads(table.read_text())["entries"]
    assert len(entries) == 4 and {(e["mixture"], e["seed"]) for e in entries} == {
        ("base", 0), ("base", 1), ("stall", 0), ("stall", 1)}
    assert all(e["epochs"] == 1 and e["steps_per_epoch"] == 2 and e["episodes_evaluated"] == 2 for e in entries)
    # A cell run with another schedule is not reused.
    changed = run_ablation(AblationConfig(out_dir=str(tmp_path / "parts"), max_cells=0,
                                          **{**tiny, "steps_per_epoch": 3}), progress=False)
    assert changed["cells_reused"] == 0 and len(changed["cells_pending"]) == 4
    # The same cell as a Ray task gives the same result as on the process backend.
    on_ray = run_ablation(AblationConfig(out_dir=str(tmp_path / "ray"), backend="ray", workers=1,
                                         **{**tiny, "mixtures": "base", "seeds": "0"}), progress=False)
    assert on_ray["runs"][0]["e_f_n"] == whole["runs"][0]["e_f_n"]


def test_the_envelope_flag_changes_fields_of_the_checkpoints_envelope(tiny_checkpoint, tmp_path):
    from reforce_core.evaluation.cli import _envelope
    from reforce_core.tracker.checkpoint import load_checkpoint, save_checkpoint
    from reforce_core.tracker.reference_envelope import ReferenceEnvelopeConfig

    carried = ReferenceEnvelopeConfig(lead_rate_rad=0.005, approach_max_rad=0.01, release_after_steps=10.0)
    payload = load_checkpoint(tiny_checkpoint)
    payload["runtime_settings"] = {"reference_envelope": carried.to_dict()}
    enveloped = save_checkpoint(tmp_path / "enveloped.pt", payload)
    changed = _envelope("checkpoint,lead_rate_rad=0.007, approach_max_rad=0", str(enveloped))
    assert changed == {**carried.to_dict(), "lead_rate_rad": 0.007, "approach_max_rad": 0.0}
    assert changed["release_after_steps"] == 10.0   # a field not named keeps the checkpoint's value
    assert _envelope("lead_rate_rad=0.007")["release_after_steps"] == 0.0   # without 'checkpoint': the defaults
    assert _envelope("checkpoint", str(enveloped)) == "checkpoint"
    with pytest.raises(ValueError, match="unknown reference envelope field"):
        _envelope("checkpoint,lead_rate=0.007", str(enveloped))
    with pytest.raises(ValueError, match="carries no reference envelope"):
        _envelope("checkpoint,lead_rate_rad=0.007", str(tiny_checkpoint))
    with pytest.raises(ValueError, match="KEY=VALUE"):
        _envelope("checkpoint,lead_rate_rad", str(enveloped))


def test_a_reference_delay_changes_only_the_delayed_controller_and_is_recorded(inline_results, eval_dataset,
                                                                                 tiny_checkpoint):
    config = EvalConfig(data=str(eval_dataset), controllers=("replay", "admittance", "reforce"), episodes=3,
                        suite="default", seed=2, checkpoint=str(tiny_checkpoint), chunk_size=2,
                        reference_delay_steps={"replay": 8})
    delayed = evaluate(config, progress=False)
    assert delayed["config"]["reference_delay_steps"] == {"replay": 8}

    def rows(results, name):
        return [o for o in results["outcomes"] if o["controller"] == name]

    for name in ("admittance", "reforce"):                 # same reference, same episodes: the same outcomes
        assert rows(delayed, name) == rows(inline_results, name)
    assert [o["e_f"] for o in rows(delayed, "replay")] != [o["e_f"] for o in rows(inline_results, "replay")]


def test_the_eval_flag_parses_per_controller_and_refuses_what_is_not_evaluated(eval_dataset):
    from reforce_core.evaluation.cli import reference_delays

    assert reference_delays(None, "replay,admittance") == {}
    assert reference_delays("8", "replay, admittance") == {"replay": 8, "admittance": 8}
    assert reference_delays("admittance=8,reforce=4", "admittance,reforce") == {"admittance": 8, "reforce": 4}
    with pytest.raises(ValueError, match="NAME=STEPS"):
        reference_delays("admittance=eight", "admittance")
    with pytest.raises(ValueError, match="NAME=STEPS"):
        reference_delays("late", "admittance")
    with pytest.raises(ValueError, match="reforce, which is not evaluated"):
        EvalConfig(data=str(eval_dataset), controllers=("replay",), reference_delay_steps={"reforce": 4})
    with pytest.raises(ValueError, match="whole number"):
        EvalConfig(data=str(eval_dataset), controllers=("replay",), reference_delay_steps={"replay": -2})
