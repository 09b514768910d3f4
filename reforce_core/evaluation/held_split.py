"""Where two controllers' held-object counts differ: the episodes one held and the other dropped, split by how far the
object slipped.

The hold metric (``reforce_core.data.hold``) calls an object held when it moved less than the slip limit (20 mm)
relative to the palm during the hold. Many of the episodes where two controllers differ are slips a few millimetres
either side of that limit, which a small change anywhere in a rollout moves across it; others are clear drops. This
module counts the two kinds, and, given the demonstrations' own hold results, how many of a controller's drops are
episodes whose demonstration (the intended contact) dropped its object too. Lengths in m.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

from reforce_core.data.hold import HOLD_SLIP_LIMIT_M

NEAR_LIMIT_FACTOR = 1.5    # a drop whose slip is under 1.5 x the limit (30 mm) is near the limit
CLEAR_DROP_FACTOR = 5.0    # one at or over 5 x the limit (100 mm) is a clear drop


@dataclass
class DropSplit:
    """One controller's drops among the discordant episodes: ``dropped`` (it dropped, the other held), of them
    ``near_limit`` (slip under NEAR_LIMIT_FACTOR x the limit), ``clear`` (at or over CLEAR_DROP_FACTOR x the limit),
    ``demonstration_dropped`` (the episode's demonstration dropped too; None when unknown) and the episode indices."""

    dropped: int = 0
    near_limit: int = 0
    clear: int = 0
    demonstration_dropped: int | None = None
    episodes: list[int] = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)


def held_split(outcomes: list[dict], first: str, second: str, demonstration_held: dict[int, bool] | None = None,
               slip_limit_m: float = HOLD_SLIP_LIMIT_M) -> dict[str, DropSplit]:
    """{controller: DropSplit} for ``first`` and ``second`` over the episodes both completed. ``outcomes``: the
    ``outcomes`` of ``reforce eval``'s JSON (dicts with controller, episode_index, held, object_slip_m, failed);
    ``demonstration_held``: episode index -> whether its demonstration held the object (optional)."""
    by: dict[str, dict[int, dict]] = {first: {}, second: {}}
    for o in outcomes:
        if o["controller"] in by and not o.get("failed"):
            by[o["controller"]][int(o["episode_index"])] = o
    for name in (first, second):
        if not by[name]:
            raise ValueError(f"no completed outcomes of {name!r} in the results")
    common = sorted(set(by[first]) & set(by[second]))
    known = None if demonstration_held is None else 0   # demonstration_dropped counts only when it can be known
    split = {first: DropSplit(demonstration_dropped=known), second: DropSplit(demonstration_dropped=known)}
    for episode in common:
        a, b = by[first][episode], by[second][episode]
        if bool(a["held"]) == bool(b["held"]):
            continue
        loser = first if not a["held"] else second
        row, slip = split[loser], float(by[loser][episode]["object_slip_m"])
        row.dropped += 1
        row.episodes.append(episode)
        row.near_limit += slip < NEAR_LIMIT_FACTOR * slip_limit_m
        row.clear += slip >= CLEAR_DROP_FACTOR * slip_limit_m
        if demonstration_held is not None:
            row.demonstration_dropped += not demonstration_held[episode]
    return split
