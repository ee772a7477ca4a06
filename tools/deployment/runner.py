"""Run the processes of a ``deploy plan`` on this machine, as the plan's hosts would.

Used by ``swarmpose bench tls`` and the multi-machine tests.  A plan's command lines are
relative to their host directory, so each child runs with that directory as its working
directory, optionally behind a prefix such as ``ip netns exec NS`` (which execs the
command, so the child's parent is still this process and ``--watch-parent`` works).  The
children belong to a :class:`swarmpose.tools.launch.processes.ProcessGroup`: they watch this process and
are all stopped together.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path
from typing import Any

from swarmpose.errors import SwarmposeError
from swarmpose.problem.scenario import Scenario
from swarmpose.tools.deployment.inventory import Host, Inventory, SecuritySpec
from swarmpose.tools.deployment.plan import write_plan
from swarmpose.tools.launch.processes import ENTRY_POINTS, Child, ProcessGroup, cli_command, free_port


def write_loopback_plan(scenario: Scenario, out: str | Path, security: SecuritySpec, namespace: str,
                        mode: str = "pose", rate: float = 100.0) -> dict[str, Any]:
    """A one-host plan on 127.0.0.1 (a free port, bound to loopback only) with an observer."""
    host = Host(name="local", address="127.0.0.1", listen="127.0.0.1", agents=scenario.agents(), links=[])
    inventory = Inventory(path="<loopback>", namespace=namespace, port=free_port(),
                          install_dir=str((Path(out) / host.name).resolve()), swarmpose="swarmpose",
                          security=security, mode=mode, rate=rate, hosts=[host], observer_router="local")
    return write_plan(inventory, scenario, out)


def load_plan(directory: str | Path) -> dict[str, Any]:
    """The ``plan.json`` that ``deploy plan`` wrote into ``directory``."""
    path = Path(directory) / "plan.json"
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise SwarmposeError(f"{path}: no such file (not a `swarmpose deploy plan` directory)") from None


def observer_command(plan: dict[str, Any], json_path: str, timeout_s: float, tol: float) -> list[str]:
    """The plan's observer command writing a JSON report instead of showing the dashboard."""
    if plan.get("observer") is None:
        raise SwarmposeError("this plan has no observer ([observer] router = HOST in the inventory)")
    argv = [a for a in plan["observer"]["command"] if a != "--dashboard"]
    return [*argv, "--json", json_path, "--timeout", f"{timeout_s:g}", "--tol", f"{tol:g}"]


class PlanGroup(ProcessGroup):
    """A :class:`ProcessGroup` whose children run plan command lines from their host directories."""

    def start_planned(self, name: str, argv: list[str], cwd: str | Path, prefix: list[str] | None = None) -> Child:
        """Start ``argv`` (a plan command: ``swarmpose ...``) in ``cwd``; output to ``<log_dir>/<name>.log``.

        Agents and routers also watch this process (``observe`` ends by its own ``--timeout``).
        """
        log = self.log_dir / f"{name}.log"
        args = argv[1:] + (["--watch-parent", str(os.getpid())] if argv[1] in ENTRY_POINTS else [])
        command = [*(prefix or []), *cli_command(*args)]
        with open(log, "ab") as out:
            popen = subprocess.Popen(command, cwd=cwd, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT,
                                     env={**os.environ, "PYTHONUNBUFFERED": "1"})
        child = Child(name=name, args=list(argv[1:]), popen=popen, log=log)
        self.children[name] = child
        return child
