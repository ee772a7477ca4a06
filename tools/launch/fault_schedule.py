"""Fault schedules for ``spawn --faults FILE.json``: kill, restart, freeze agents and the router.

A schedule is a JSON list (or ``{"faults": [...]}``) of events ``{"at": seconds, "action": ...,
"agent": id}``; ``at`` counts from the moment the whole team is first alive, so a schedule
means the same thing however long start-up takes.  Actions:

* ``kill`` (SIGKILL), ``term`` (SIGTERM), ``restart`` (start the agent again, same flags),
  ``stop`` (SIGSTOP: a frozen agent), ``cont`` (SIGCONT) — these need ``agent``;
* ``kill-router`` (SIGKILL), ``restart-router`` (same endpoint).
"""

from __future__ import annotations

import json
import signal
from dataclasses import dataclass
from pathlib import Path

from swarmpose.errors import InputError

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


def load_schedule(path: str, agents: list[int]) -> list[FaultEvent]:
    """Read and validate a schedule; events sorted by time."""
    try:
        doc = json.loads(Path(path).read_text())
    except OSError as exc:
        raise InputError(path, None, f"cannot read: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise InputError(path, exc.lineno, f"not valid JSON: {exc.msg}") from None
    items = doc.get("faults") if isinstance(doc, dict) else doc
    if not isinstance(items, list):
        raise InputError(path, None, 'expected a list of events or {"faults": [...]}')
    events = []
    for k, item in enumerate(items):
        where = f"faults[{k}]"
        if not isinstance(item, dict):
            raise InputError(path, None, f"{where}: expected an object")
        at, action, agent = item.get("at"), item.get("action"), item.get("agent")
        if isinstance(at, bool) or not isinstance(at, (int, float)) or at < 0:
            raise InputError(path, None, f"{where}.at: expected seconds ≥ 0, got {at!r}")
        if action not in ACTIONS:
            raise InputError(path, None, f"{where}.action: {action!r} is not one of {', '.join(ACTIONS)}")
        if action in ("kill-router", "restart-router"):
            if agent is not None:
                raise InputError(path, None, f"{where}: {action} takes no agent")
        elif agent not in agents:
            raise InputError(path, None, f"{where}.agent: {agent!r} is not an agent of the scenario")
        events.append(FaultEvent(float(at), action, agent))
    return sorted(events, key=lambda e: e.at)
