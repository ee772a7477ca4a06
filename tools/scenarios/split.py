"""``scenario split``: one ``swarmpose-agent/1`` file per agent (:mod:`swarmpose.problem.agent_file`).

Each file holds only what its agent knows — its id, its own raw measurements and start (the
consensus section, when every agent has one pose), its poses and the measurements incident to
them (the gauss-newton section), its true rotation when the scenario has truth, and the
scenario's provenance — so an agent on another machine runs with
``swarmpose agent --config DIR/agent-<id>.json --connect ...``.
"""

from __future__ import annotations

from pathlib import Path

from swarmpose.errors import SwarmposeError
from swarmpose.problem.agent_file import save_agent_file
from swarmpose.problem.scenario import Scenario


def agent_file_name(agent: int) -> str:
    """``agent-<id>.json``: the file name ``split`` and ``deploy plan`` give agent ``agent``."""
    return f"agent-{agent}.json"


def split_scenario(scenario: Scenario, out: str | Path, agents: list[int] | None = None) -> list[Path]:
    """Write the per-agent files of ``agents`` (default: every agent) into ``out``; returns their paths."""
    directory = Path(out)
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SwarmposeError(f"{out}: cannot create directory: {exc.strerror}") from None
    written = []
    for agent in scenario.agents() if agents is None else agents:
        path = directory / agent_file_name(agent)
        save_agent_file(scenario, agent, path)
        written.append(path)
    return written
