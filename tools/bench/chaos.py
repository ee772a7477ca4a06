"""The seeded chaos of ``bench soak``: agents killed and restarted, frozen and thawed, the router
killed and restarted, every fault undone before the next one.

An *episode* is one fault and its undoing.  Episodes start every ``period_s`` seconds after a
fault-free warm-up (times count from the team's first all-alive moment, as a fault schedule's do)
and each is undone after a delay drawn uniformly from :data:`UNDO_FRACTION` × ``period_s``, so the
team has the rest of the period to reconverge before the next episode.  Every ``router_every``-th
episode restarts the router; the others kill or freeze 1 to ``max_down`` agents (a seeded choice),
chosen so that the team can always recover:

* agents down together are never neighbours, so each has every neighbour alive to resume from
  (a restarted agent takes up the state its neighbours hold for it);
* the agents of an episode are neither the previous episode's agents nor their neighbours, so a
  restarted agent still finishing its start-up never loses a neighbour it is asking for its state.

:func:`schedule_events` turns the episodes into the events of a fault schedule
(:mod:`swarmpose.tools.launch.fault_schedule`), which ``spawn`` applies.
"""

from __future__ import annotations

import random
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from swarmpose.errors import SwarmposeError

# The delay before a fault is undone, as a fraction of the period between episodes.
UNDO_FRACTION = (0.2, 0.4)
UNDO_ACTION = {"kill": "restart", "stop": "cont"}


@dataclass(frozen=True)
class Episode:
    """One fault (``kind``: kill, stop or router) applied at ``at`` and undone at ``undo_at``."""

    kind: str
    at: float
    undo_at: float
    agents: tuple[int, ...] = ()

    def events(self) -> list[dict[str, Any]]:
        """This episode as fault-schedule events: the faults at ``at``, their undoing at ``undo_at``."""
        if self.kind == "router":
            return [{"at": self.at, "action": "kill-router"}, {"at": self.undo_at, "action": "restart-router"}]
        undo = UNDO_ACTION[self.kind]
        return ([{"at": self.at, "action": self.kind, "agent": a} for a in self.agents]
                + [{"at": self.undo_at, "action": undo, "agent": a} for a in self.agents])


@dataclass(frozen=True)
class ChaosPlan:
    """How much chaos: the soak's length, its fault-free warm-up and the period between episodes (s),
    the most agents down at once, every how many episodes the router restarts (0: never), the seed."""

    duration_s: float
    warmup_s: float
    period_s: float
    max_down: int = 2
    router_every: int = 10
    seed: int = 1

    def starts(self) -> list[float]:
        """The episodes' start times: every period after the warm-up, each with a whole period before
        the end."""
        count = int((self.duration_s - self.warmup_s) // self.period_s)
        if count < 1:
            raise SwarmposeError(f"a soak of {self.duration_s:g} s has no room for a fault after a warm-up of "
                                 f"{self.warmup_s:g} s with a period of {self.period_s:g} s")
        return [self.warmup_s + k * self.period_s for k in range(count)]


def _pick_agents(rng: random.Random, neighbours: Mapping[int, set[int]], previous: tuple[int, ...],
                 count: int) -> tuple[int, ...]:
    """Up to ``count`` agents, pairwise not neighbours, avoiding ``previous`` and (where the team
    allows it) their neighbours."""
    blocked = set(previous).union(*(neighbours[a] for a in previous))
    candidates = [a for a in sorted(neighbours) if a not in blocked] or [
        a for a in sorted(neighbours) if a not in previous]
    rng.shuffle(candidates)
    chosen: list[int] = []
    for a in candidates:
        if len(chosen) < count and not neighbours[a] & set(chosen):
            chosen.append(a)
    return tuple(sorted(chosen))


def chaos_episodes(neighbours: Mapping[int, set[int]], plan: ChaosPlan) -> list[Episode]:
    """The episodes of ``plan`` for a team whose agents have these ``neighbours`` (same seed, same
    episodes)."""
    if len(neighbours) < 2:
        raise SwarmposeError("a soak needs at least 2 agents")
    if not 1 <= plan.max_down < len(neighbours):
        raise SwarmposeError(f"--max-down {plan.max_down}: expected 1 to {len(neighbours) - 1} for "
                             f"{len(neighbours)} agents")
    rng = random.Random(plan.seed)
    low, high = UNDO_FRACTION
    episodes: list[Episode] = []
    previous: tuple[int, ...] = ()
    for k, at in enumerate(plan.starts()):
        undo_at = at + rng.uniform(low, high) * plan.period_s
        if plan.router_every and k % plan.router_every == plan.router_every - 1:
            episodes.append(Episode("router", at, undo_at))
            previous = ()
            continue
        kind = rng.choice(("kill", "stop"))
        previous = _pick_agents(rng, neighbours, previous, rng.randint(1, plan.max_down))
        episodes.append(Episode(kind, at, undo_at, previous))
    return episodes


def schedule_events(episodes: list[Episode]) -> list[dict[str, Any]]:
    """Every episode's events, in time order: the document of a ``--faults`` schedule file."""
    return sorted((e for episode in episodes for e in episode.events()), key=lambda e: e["at"])
