"""Which robots a control instance may drive: liveliness claims (docs/topics.md).

Each instance holds `keys.claim(id)` for every robot it drives and
`keys.claim_holder(id, instance)` naming itself. Before declaring, `check_claims` refuses
robots someone already holds; two instances that passed it at the same moment both hold
tokens afterwards, and `rival_claims` names the ones this instance must yield (the rival
whose name sorts first keeps them).
"""

from __future__ import annotations

from soccer.fabric.port import Bus


class ClaimError(RuntimeError):
    """Another live control instance already drives one of our robots."""


def check_claims(port: Bus, robot_ids: list[int], timeout_s: float) -> None:
    """Raise ClaimError if a live control instance already claims one of `robot_ids`."""
    taken: set[int] = set()
    for key in port.alive("soccer/alive/control-robot/*", timeout_s):
        try:
            taken.add(int(key.rsplit("/", 1)[1]))
        except ValueError:
            continue
    clash = sorted(taken & set(robot_ids))
    if clash:
        raise ClaimError(
            f"robots {clash} are already claimed by a live control instance "
            f"(liveliness keys soccer/alive/control-robot/<id>); pick a disjoint --robots set"
        )


def rival_claims(
    port: Bus, robot_ids: list[int], instance: str, settle_s: float
) -> list[tuple[int, str]]:
    """(robot id, rival instance) pairs this instance loses: another live holder of one of
    its robots whose name sorts before `instance`."""
    rivals: set[tuple[int, str]] = set()
    for key in port.alive("soccer/alive/control-robot/*/*", settle_s):
        parts = key.split("/")
        try:
            rid, inst = int(parts[3]), parts[4]
        except (IndexError, ValueError):
            continue
        if rid in robot_ids and inst != instance:
            rivals.add((rid, inst))
    return sorted(r for r in rivals if r[1] < instance)
