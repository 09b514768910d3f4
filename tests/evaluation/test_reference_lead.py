"""scripts/reference_lead.py: how far the future-window F* leads the force E_F is measured against."""
import json

import numpy as np
import pytest

from reforce_core.data.reference import future_mean_reference


def test_a_ramp_is_best_followed_half_the_window_late(load_script):
    lead = load_script("reference_lead")
    t = np.arange(200, dtype=float)
    force = np.clip((t - 50) / 40.0, 0.0, 1.0)[:, None] * np.array([[1.0, 2.0]])   # a 0.4 s ramp, two fingers
    reference = future_mean_reference(force, 16)
    errors = lead.follower_errors(force, reference, 16)
    assert errors[0] == pytest.approx(np.abs(reference - force).mean())
    assert int(np.argmin(errors)) in (8, 9)            # the window's mean sits 8.5 steps ahead
    assert errors[int(np.argmin(errors))] < 0.2 * errors[0]   # only the ramp's corners are left
    assert np.array_equal(lead.delayed(force, 3)[:4, 0], [force[0, 0]] * 4)


def test_the_cli_prints_and_writes_the_curve(load_script, eval_dataset, tmp_path, capsys):
    lead = load_script("reference_lead")
    out = tmp_path / "lead.json"
    assert lead.main([str(eval_dataset), "--split", "test", "--max-delay", "10", "--json", str(out)]) == 0
    curve = json.loads(out.read_text())
    assert len(curve["e_f_n_by_delay"]) == 11 and curve["episodes"] > 0
    assert curve["e_f_n_by_delay"][curve["best_delay_steps"]] == min(curve["e_f_n_by_delay"])
    assert "<- least" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        lead.main([str(eval_dataset), "--split", "nosuchsplit"])
