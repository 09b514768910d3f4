"""The learned-reference evaluation's command latency (``command_delay_steps``: the ROS graph's timing when
its driver steps on a timer) delays the applied commands and nothing else."""
from __future__ import annotations

import pytest

from reforce_core.evaluation.learned import LearnedEvalConfig, run_outcomes


def test_command_delay_is_validated():
    with pytest.raises(ValueError, match="command_delay_steps"):
        LearnedEvalConfig(task="paper_cup", command_delay_steps=-1)


def test_a_late_command_changes_the_contact_but_not_the_trial():
    base = dict(task="paper_cup", trials=1, suite="nominal", seed=3, compositions=("admittance",))
    (now,) = run_outcomes(LearnedEvalConfig(**base), progress=False)
    (zero,) = run_outcomes(LearnedEvalConfig(**base, command_delay_steps=0), progress=False)
    (late,) = run_outcomes(LearnedEvalConfig(**base, command_delay_steps=3), progress=False)
    timing = ("act",)   # query latencies (ms) of this machine
    assert {k: v for k, v in zero.items() if k not in timing} == {k: v for k, v in now.items() if k not in timing}
    assert late["steps"] == now["steps"] and late["max_force_n"] != now["max_force_n"]
