"""``swarmpose bench soak``: a team under chaos for minutes — does it always recover, does anything grow?

One random-geometric team of real processes runs for ``--minutes`` (counted from its first all-alive
moment) while a seeded schedule (:mod:`~swarmpose.tools.bench.chaos`) kills and restarts, freezes
and thaws agents and restarts the router every ``--period`` seconds, through ``spawn``'s own fault
runner and process group.  The observer watches the whole time: its convergence verdict is held back
until the time is over.  The bench reports, for each fault, when it was applied and undone and when
the team had reconverged (:mod:`~swarmpose.tools.bench.recovery`); every ``--sample`` seconds the RSS,
open file descriptors and threads of every process it started and of itself, the observer
(:mod:`~swarmpose.tools.bench.sampling`), judged for growth (:mod:`~swarmpose.tools.bench.footprint`);
and, once the team is stopped, any of its processes still running.
"""

from __future__ import annotations

import datetime
import json
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarmpose.errors import SwarmposeError
from swarmpose.problem.scenario import Scenario, save_scenario
from swarmpose.runtime.arguments import non_negative, non_negative_int, output_dir, positive, positive_int
from swarmpose.runtime.flags import flag
from swarmpose.runtime.lease import lease_flag
from swarmpose.runtime.pacing import AUTO, rate_flag
from swarmpose.runtime.settings import AgentSettings
from swarmpose.tools.bench.chaos import ChaosPlan, chaos_episodes, schedule_events
from swarmpose.tools.bench.footprint import JUDGED, MIN_FIT_SAMPLES, footprint
from swarmpose.tools.bench.growth import FLOORS, NOISE_K, RULE
from swarmpose.tools.bench.recovery import RecoveryTracker
from swarmpose.tools.bench.sampling import ProcessSampler, leftovers
from swarmpose.tools.launch.processes import ProcessGroup
from swarmpose.tools.launch.spawn import FaultRunner, SpawnOptions, TeamAborted, spawn
from swarmpose.tools.scenarios import generators
from swarmpose.tools.verdicts import TeamResult

# Observer budget beyond the soak itself: for the team to start (20 agents on a busy 2-core host) and
# to reconverge after the time is over.
START_BUDGET_S = 180.0
END_BUDGET_S = 60.0


@dataclass(frozen=True)
class SoakBench:
    """``bench soak``: length, team, chaos (seed, period, warm-up, agents down at once, router restarts),
    sampling period and the agents' rate, lease and tolerance."""

    minutes: float = flag(10.0, "--minutes", "length of the soak from the team's first all-alive moment",
                          metavar="M", parse=positive)
    agents: int = flag(20, "--agents", "team size (random-geometric)", parse=positive_int)
    seed: int = flag(1, "--seed", "seed of the scenario and of the fault schedule")
    period: float = flag(8.0, "--period", "seconds between faults; each is undone after 0.2 to 0.4 of it",
                         metavar="S", parse=positive)
    sample: float = flag(1.0, "--sample", "seconds between samples of every process's RSS, fds and threads",
                         metavar="S", parse=positive)
    warmup: float = flag(30.0, "--warmup", "fault-free seconds first; also what each process's growth fit "
                         "leaves out of its start", metavar="S", parse=non_negative)
    max_down: int = flag(2, "--max-down", "most agents killed or frozen at once", parse=positive_int)
    router_every: int = flag(20, "--router-every", "every how many faults the router restarts (0: never)",
                             metavar="K", parse=non_negative_int)
    rate: float | str = flag(AUTO, "--rate", "agent rate in Hz, or auto (the agents' own rule: up to 100 Hz, "
                             "slower while the states they receive queue)", metavar="HZ|auto", parse=rate_flag)
    # fixed, not spawn's fitted lease: a freeze lasts 0.2–0.4 of the period and must outlast the lease
    # to be seen; a lease fitted to a loaded host can be longer than that
    lease_ms: int | str = flag(1000, "--lease-ms", "Zenoh link lease of router, agents and observer, in ms, or "
                               "auto (spawn's, fitted to the team and the host's cores and load)",
                               metavar="MS|auto", parse=lease_flag)
    tol: float = flag(1e-6, "--tol", "converged when the relative distance is below TOL", parse=positive)
    logs: str | None = flag(None, "--logs", "keep the children's logs in DIR (default: a temporary folder, removed)",
                            metavar="DIR", parse=output_dir)

    def __post_init__(self) -> None:
        if self.agents < 2:
            raise SwarmposeError(f"--agents {self.agents}: a soak needs at least 2 agents")
        if self.max_down >= self.agents:
            raise SwarmposeError(f"--max-down {self.max_down}: expected fewer than --agents {self.agents}")
        self.plan().starts()  # raises when no fault fits

    def plan(self) -> ChaosPlan:
        return ChaosPlan(duration_s=self.minutes * 60.0, warmup_s=self.warmup, period_s=self.period,
                         max_down=self.max_down, router_every=self.router_every, seed=self.seed)


def agent_neighbours(scenario: Scenario) -> dict[int, set[int]]:
    """Every agent's neighbours in the measurement graph."""
    out: dict[int, set[int]] = {a: set() for a in scenario.agents()}
    for i, j in scenario.edges.tolist():
        a, b = scenario.agent_of(int(i)), scenario.agent_of(int(j))
        if a != b:
            out[a].add(b)
            out[b].add(a)
    return out


def _run(path: Path, workdir: Path, namespace: str, options: SoakBench, tracker: RecoveryTracker,
         sampler: ProcessSampler) -> tuple[TeamResult, list[list[str]]]:
    """The team under its schedule; returns the observer's result and the markers of its processes
    (its namespace and router endpoint)."""
    schedule = workdir / "faults.json"
    schedule.write_text(json.dumps(schedule_events([r.episode for r in tracker.records])))
    markers = [["--namespace", namespace]]

    def on_start(group: ProcessGroup, runner: FaultRunner) -> None:
        sampler.attach(group)
        tracker.attach(runner)
        router = group.children.get("router")
        if router is not None:
            markers.append(["--listen", router.args[router.args.index("--listen") + 1]])

    spawn_options = SpawnOptions(namespace=namespace, logs=options.logs or str(workdir / "logs"), faults=str(schedule),
                                 agent=AgentSettings(rate=options.rate, lease_ms=options.lease_ms),
                                 tol=options.tol, timeout_s=START_BUDGET_S + options.minutes * 60.0 + END_BUDGET_S)
    try:
        result = spawn(str(path), spawn_options, on_tick=[tracker.tick, sampler.tick], on_start=on_start,
                       hold=tracker.holding)
    except TeamAborted as exc:
        result = exc.result
    tracker.finish()
    return result, markers


def _settings(options: SoakBench) -> dict[str, Any]:
    """The soak's settings as the JSON document gives them."""
    return {"minutes": options.minutes, "agents": options.agents, "seed": options.seed, "period_s": options.period,
            "sample_s": options.sample, "warmup_s": options.warmup, "max_down": options.max_down,
            "router_every": options.router_every, "rate_hz": options.rate, "lease_ms": options.lease_ms,
            "tol": options.tol, "logs": options.logs}


def bench_soak(options: SoakBench, progress: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """The soak of ``options``; ``progress(row)`` after each fault's reconvergence window."""
    started = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    scenario = generators.random_geometric(options.agents, seed=options.seed)
    episodes = chaos_episodes(agent_neighbours(scenario), options.plan())
    tracker = RecoveryTracker(episodes, options.minutes * 60.0, options.tol, progress)
    sampler = ProcessSampler(options.sample, START_BUDGET_S + options.minutes * 60.0 + END_BUDGET_S)
    namespace = f"soak{os.getpid()}s{options.seed}"
    with tempfile.TemporaryDirectory(prefix="swarmpose-bench-soak-") as tmp:
        path = Path(tmp) / "scenario.json"
        save_scenario(scenario, path)
        result, markers = _run(path, Path(tmp), namespace, options, tracker, sampler)
    report = result.report
    alive = report.get("first_all_alive_s")
    prints = footprint(sampler.incarnations(), None if alive is None else alive + options.warmup, options.warmup)
    faults = tracker.summary()
    orphans = leftovers(sampler.started, markers)
    ok = (report.get("verdict") == "converged" and not report.get("aborted") and faults["all_recovered"]
          and prints["no_growth"] and not orphans)
    return {
        "benchmark": "soak", "started": started, "namespace": namespace, **_settings(options),
        "cpus": os.cpu_count(), "load_average": sampler.load_average(), "samples_truncated": sampler.truncated,
        "verdict": report.get("verdict"), "aborted": report.get("aborted"), "wall_s": report.get("wall_s"),
        "lease_ms_used": report.get("lease_ms"), "first_all_alive_s": alive,
        "distance": report.get("distance_to_equilibrium"),
        "faults": faults, "episodes": [r.to_dict() for r in tracker.records],
        "growth_rule": {"rule": RULE, "noise_k": NOISE_K, "floors": FLOORS, "judged": list(JUDGED),
                        "min_fit_samples": MIN_FIT_SAMPLES,
                        "fit_from": "the end of the warm-up, or warmup_s after the process's first sample"},
        "footprint": prints["kinds"], "processes": prints["processes"], "no_growth": prints["no_growth"],
        "started_processes": len(sampler.started), "orphans": orphans, "ok": ok,
        "events": {kind: sum(1 for e in report.get("events", []) if e["event"] == kind) for kind in ("join", "leave")},
        "messages": report.get("messages"), "iterations": report.get("iterations"),
        "faults_applied": report.get("faults_applied", []),
    }
