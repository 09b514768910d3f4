"""The paired count difference between two controllers and its bootstrap interval, on hand-made outcomes."""
from reforce_core.evaluation.evaluate import format_count_differences, paired_count_difference, paired_count_differences
from reforce_core.evaluation.metrics import EpisodeOutcome


def outcome(controller, episode, held, success=False, failed=False):
    return EpisodeOutcome(controller=controller, episode_index=episode, object_family="sphere", perturbation="nominal",
                          seed=0, n_steps=10, failed=failed, held=held, success=success)


def test_difference_counts_paired_episodes_only():
    outcomes = ([outcome("reforce", i, held=i < 8) for i in range(10)]
                + [outcome("admittance", i, held=i < 5) for i in range(10)]
                + [outcome("reforce", 10, held=True), outcome("admittance", 10, held=False, failed=True)])
    row = paired_count_difference(outcomes, "reforce", "admittance", "held")
    assert row["difference"] == 3 and row["episodes"] == 10   # episode 10 failed for admittance: not paired
    low, high = row["ci95"]
    assert 0 <= low <= 3 <= high <= 6   # every episode differs by 0 or +1: the sum lies in [0, 10], centred near 3


def test_identical_controllers_have_a_zero_interval():
    outcomes = [outcome(c, i, held=i % 2 == 0) for c in ("reforce", "admittance") for i in range(20)]
    assert paired_count_difference(outcomes, "reforce", "admittance", "held") == {
        "difference": 0, "ci95": [0.0, 0.0], "episodes": 20}


def test_differences_for_every_count_and_their_line():
    outcomes = [outcome("reforce", 0, held=True, success=True), outcome("admittance", 0, held=False)]
    rows = paired_count_differences(outcomes, "reforce", "admittance")
    assert set(rows) == {"force_safe_success", "over_force", "severe_missing_contact", "held"}
    assert rows["held"]["difference"] == 1 and rows["over_force"]["difference"] == 0
    assert format_count_differences(rows).startswith("success +1 [+1, +1], over-F +0 [+0, +0]")
    assert paired_count_differences(outcomes, "reforce", "replay") is None
