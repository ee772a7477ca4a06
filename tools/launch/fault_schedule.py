"""Fault schedules for ``spawn --faults FILE.json``: kill, restart, freeze agents and the router.

A schedule is a JSON list (or ``{"faults": [...]}``) of events ``{"at": seconds, "action": ...,
"agent": id}``; ``at`` counts from the moment the whole team is first alive, so a schedule
means the same thing however long start-up takes.  Actions:

* ``kill`` (SIGKILL), ``term`` (SIGTERM), ``restart`` (start the agent again, same flags),
  ``stop`` (SIGSTOP: a frozen agent), ``cont`` (SIGCONT) — these need ``agent``;
* ``kill-router`` (SIGKILL), ``restart-router`` (same endpoint).
"""

from __future__ import annotations

import signal
import sys
from dataclasses import dataclass

from swarmpose.errors import InputError, parse_json, shown
from swarmpose.tools.formats.text import read_text

AGENT_ACTIONS = {"kill": signal.SIGKILL, "term": signal.SIGTERM, "stop": signal.SIGSTOP, "cont": signal.SIGCONT}
ACTIONS = (*AGENT_ACTIONS, "restart", "kill-router", "restart-router")


@dataclass(frozen=True)
class FaultEvent:
    """One scheduled fault."""

    at: float
    action: str
    agent: int | None = None

    @property
    def target(self) -> str:
        return "router" if self.agent is None else f"agent-{self.agent}"


def _event(path: str, where: str, item: object, agents: list[int]) -> FaultEvent:
    """One event of the schedule, validated: finite ``at`` ≥ 0, a known action, an agent of the
    scenario (an integer) for the agent actions and none for the router's."""
    if not isinstance(item, dict):
        raise InputError(path, None, f"{where}: expected an object")
    at, action, agent = item.get("at"), item.get("action"), item.get("agent")
    if isinstance(at, bool) or not isinstance(at, (int, float)) or not 0 <= at <= sys.float_info.max:
        raise InputError(path, None, f"{where}.at: expected seconds ≥ 0, got {shown(at)}")
    if not isinstance(action, str) or action not in ACTIONS:
        raise InputError(path, None, f"{where}.action: {shown(action)} is not one of {', '.join(ACTIONS)}")
    if action in ("kill-router", "restart-router"):
        if agent is not None:
            raise InputError(path, None, f"{where}: {action} takes no agent")
    elif isinstance(agent, bool) or not isinstance(agent, int) or agent not in agents:
        raise InputError(path, None, f"{where}.agent: {shown(agent)} is not an agent of the scenario")
    return FaultEvent(float(at), action, agent)


def load_schedule(path: str, agents: list[int]) -> list[FaultEvent]:
    """Read and validate a schedule; events sorted by time."""
    doc = parse_json(read_text(path), path)
    items = doc.get("faults") if isinstance(doc, dict) else doc
    if not isinstance(items, list):
        raise InputError(path, None, 'expected a list of events or {"faults": [...]}')
    events = [_event(path, f"faults[{k}]", item, agents) for k, item in enumerate(items)]
    return sorted(events, key=lambda e: e.at)
