"""``swarmpose scenario split SCENARIO --out DIR``: one ``swarmpose-agent/1`` file per agent.

Each file holds only what its agent knows (its id, its neighbours' ids, its own raw
measurements, its initial estimate, its true rotation when the scenario has truth — what
``--mode translation`` uses — and the scenario's provenance), so an agent on another
machine runs with ``swarmpose agent --config DIR/agent-<id>.json --connect ...``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from swarmpose.problem.agent_file import save_agent_config
from swarmpose.errors import SwarmposeError
from swarmpose.problem.local import local_problem
from swarmpose.problem.scenario import Scenario, load_scenario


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
        save_agent_config(local_problem(scenario, agent), scenario, path)
        written.append(path)
    return written


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("split", help="write one per-agent file (what that agent knows) per agent")
    p.add_argument("scenario")
    p.add_argument("--out", required=True, metavar="DIR", help="directory for agent-<id>.json files")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    written = split_scenario(scenario, args.out)
    print(f"wrote {len(written)} agent files to {args.out} ({scenario.name}, ids {scenario.agents()[0]}.."
          f"{scenario.agents()[-1]})")
    return 0
