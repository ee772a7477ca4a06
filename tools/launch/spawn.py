"""``spawn``: a whole team as local processes — a router, one agent process per agent, the observer.

:func:`spawn` starts a router on a free loopback port (unless ``connect`` names one), one agent
process per agent of the scenario, and the observer in this process; it returns the
observer's verdict and report.  Whatever happens — convergence, Ctrl-C, SIGTERM, a crashed
child, an exception — every child it started is stopped before it returns.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

from swarmpose.errors import SwarmposeError
from swarmpose.problem.scenario import load_scenario
from swarmpose.runtime.lease import resolve_lease_ms
from swarmpose.runtime.settings import AgentSettings
from swarmpose.tools.launch.fault_schedule import AGENT_ACTIONS, FaultEvent, load_schedule
from swarmpose.tools.launch.processes import ProcessGroup, free_port
from swarmpose.tools.observe.observer import ObserveOptions, Observer
from swarmpose.tools.observe.watch import observe
from swarmpose.tools.verdicts import TeamResult

ROUTER_START_TIMEOUT_S = 15.0


@dataclass(frozen=True)
class SpawnOptions:
    """How :func:`spawn` runs a team: its namespace, router, logs, fault schedule, the agents' settings
    and the observer's judgement (``tol``, ``timeout_s``)."""

    namespace: str = "default"
    connect: str | None = None  # an existing router to use instead of starting one
    logs: str | None = None  # directory for the children's logs (default: a new temporary one)
    faults: str | None = None  # fault schedule file (swarmpose.tools.launch.fault_schedule)
    seed: int | None = None  # seed of the injected faults: agent i gets seed·1000 + i
    agent: AgentSettings = field(default_factory=AgentSettings)
    tol: float = 1e-6
    timeout_s: float = 60.0
    zygote: bool = True  # fork the agents from a pre-imported launcher (ProcessGroup), not exec each one


class TeamAborted(SwarmposeError):
    """A child crashed: spawn stopped every process.  ``result`` holds the report up to then."""

    def __init__(self, result: TeamResult) -> None:
        super().__init__(f"spawn stopped every process: {result.report['aborted']}")
        self.result = result


class FaultRunner:
    """Applies a fault schedule to the children, timed from the team's first all-alive moment."""

    def __init__(self, group: ProcessGroup, events: list[FaultEvent]) -> None:
        self.group = group
        self.pending = list(events)
        self.applied: list[dict] = []

    def tick(self, observer: Observer) -> None:
        start = observer.first_all_alive_s
        if start is None:
            return
        now = observer.elapsed()
        while self.pending and now - start >= self.pending[0].at:
            event = self.pending.pop(0)
            if event.action in AGENT_ACTIONS:
                self.group.signal(event.target, AGENT_ACTIONS[event.action],
                                  expected_exit=event.action in ("kill", "term"))
            elif event.action == "kill-router":
                self.group.signal("router", AGENT_ACTIONS["kill"])
            else:
                self.group.restart(event.target)
            self.applied.append({"at": event.at, "t": now, "action": event.action, "agent": event.agent})

    def running(self) -> bool:
        return bool(self.pending)


def _router_endpoint(group: ProcessGroup, options: SpawnOptions, lease_ms: int) -> str:
    """``--connect``'s endpoint, or that of a router started on a free loopback port (the zygote's
    imports overlap the router's start-up)."""
    if options.connect:
        return options.connect
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = group.start("router", ["router", "--listen", endpoint, "--lease-ms", str(lease_ms)])
    group.prepare_zygote()
    group.wait_for_line(router, "listening on", ROUTER_START_TIMEOUT_S)
    return endpoint


def _first_crash(group: ProcessGroup) -> str | None:
    """Why the team must be aborted: the first child that exited on its own, with its last lines."""
    crashed = group.crashed()
    if crashed:
        c = crashed[0]
        return f"{c.name} exited with code {c.popen.returncode}: {c.tail(3)}"
    return None


def spawn(scenario_path: str, options: SpawnOptions = SpawnOptions(), dashboard: bool = False,
          before_stop: Callable[[ProcessGroup, dict], None] | None = None,
          on_tick: Sequence[Callable[[Observer], None]] = (),
          on_start: Callable[[ProcessGroup, FaultRunner], None] | None = None,
          hold: Callable[[], bool] | None = None) -> TeamResult:
    """Start the team of ``scenario_path``, observe it to a verdict, stop it.

    ``on_tick`` run with the observer after each of its polls (progress, recorders);
    ``on_start(group, faults)`` runs once every child is started, before the observation (``bench
    soak`` samples the group's processes and times the fault runner's faults); while ``hold()`` is
    true a convergence verdict is held back, as it is while the fault schedule runs;
    ``before_stop(group, report)`` runs after the verdict while every child still runs
    (benchmarks sample the children's CPU time and memory there).  Raises :class:`TeamAborted`
    (after stopping everything) when a child crashed.
    """
    scenario = load_scenario(scenario_path)
    agents = scenario.agents()
    schedule = load_schedule(options.faults, agents) if options.faults else []
    if any(e.action.endswith("router") for e in schedule) and options.connect:
        raise SwarmposeError("a fault schedule that kills the router needs spawn's own router (no --connect)")
    # one lease for router, agents and observer, fitted to all of them (lease.py) unless given
    lease_ms = resolve_lease_ms(options.agent.lease_ms, len(agents) + 2)
    settings = replace(options.agent, lease_ms=lease_ms)
    launched = time.monotonic()
    with ProcessGroup(options.logs, zygote=options.zygote) as group:
        endpoint = _router_endpoint(group, options, lease_ms)
        # an agent restarted while the router restarts waits for it as long as the team may run
        common = ["--scenario", str(scenario_path), "--connect", endpoint, "--namespace", options.namespace,
                  "--connect-timeout", f"{max(options.timeout_s, ROUTER_START_TIMEOUT_S):g}", *settings.argv()]
        seeds = {a: ["--seed", str(options.seed * 1000 + a)] if options.seed is not None else [] for a in agents}
        group.start_many([(f"agent-{a}", ["agent", "--id", str(a), *common, *seeds[a]]) for a in agents])
        faults = FaultRunner(group, schedule)
        if on_start is not None:
            on_start(group, faults)

        watch = ObserveOptions(namespace=options.namespace, connect=(endpoint,), lease_ms=lease_ms,
                               tol=options.tol, timeout_s=options.timeout_s, expected_agents=len(agents),
                               scenario_path=str(scenario_path))
        observing = time.monotonic() - launched
        held = faults.running if hold is None else lambda: faults.running() or hold()
        result = observe(watch, dashboard=dashboard, abort=lambda: _first_crash(group),
                         on_tick=[faults.tick, *on_tick], hold=held)
        alive = result.report.get("first_all_alive_s")
        # from spawn's start (router, zygote, agents); the report's other times count from the observer's
        result.report["launch_to_all_alive_s"] = None if alive is None else observing + alive
        result.report["logs"] = str(group.log_dir)
        result.report["lease_ms"] = lease_ms
        result.report["faults_applied"] = faults.applied
        if before_stop is not None:
            before_stop(group, result.report)
    if result.report.get("aborted"):
        raise TeamAborted(result)
    return result


