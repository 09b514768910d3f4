"""held_split counts each side's drops among the discordant episodes, near the slip limit or clear, on hand-made outcomes."""
import pytest

from reforce_core.evaluation.held_split import held_split


def outcome(controller, episode, held, slip, failed=False):
    return {"controller": controller, "episode_index": episode, "held": held, "object_slip_m": slip, "failed": failed}


def test_drops_split_by_slip_and_demonstration():
    outcomes = [
        outcome("admittance", 0, True, 0.010), outcome("reforce", 0, False, 0.021),   # reforce, near the limit
        outcome("admittance", 1, True, 0.012), outcome("reforce", 1, False, 0.500),   # reforce, clear
        outcome("admittance", 2, False, 0.060), outcome("reforce", 2, True, 0.004),   # admittance, neither
        outcome("admittance", 3, False, 0.300), outcome("reforce", 3, False, 0.200),  # both dropped: not counted
        outcome("admittance", 4, True, 0.001), outcome("reforce", 4, False, 0.9, failed=True),  # failed rollout
        outcome("replay", 0, False, 1.0),
    ]
    split = held_split(outcomes, "admittance", "reforce", demonstration_held={0: True, 1: False, 2: True, 3: True, 4: True})
    assert split["reforce"].to_dict() == {"dropped": 2, "near_limit": 1, "clear": 1, "demonstration_dropped": 1,
                                          "episodes": [0, 1]}
    assert split["admittance"].to_dict() == {"dropped": 1, "near_limit": 0, "clear": 0, "demonstration_dropped": 0,
                                             "episodes": [2]}
    assert held_split(outcomes, "admittance", "reforce")["reforce"].demonstration_dropped is None
    # With the demonstrations known, a controller that dropped nothing has 0 of them, not "unknown".
    only_reforce_drops = [o for o in outcomes if o["episode_index"] in (0, 1)]
    assert held_split(only_reforce_drops, "admittance", "reforce",
                      demonstration_held={0: True, 1: False})["admittance"].demonstration_dropped == 0


def test_missing_controller_is_named():
    with pytest.raises(ValueError, match="'reforce'"):
        held_split([outcome("admittance", 0, True, 0.0)], "admittance", "reforce")
