"""``observe``: open a session, watch a team until a verdict, return it with the report."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from typing import Any

from swarmpose import families
from swarmpose.problem.scenario import load_scenario
from swarmpose.runtime import zconfig
from swarmpose.runtime.heap import HeapTrimmer
from swarmpose.tools.observe.feed import TeamFeed
from swarmpose.tools.observe.observer import ObserveOptions, Observer
from swarmpose.tools.verdicts import EXIT_BY_VERDICT, TeamResult


def observe(options: ObserveOptions, dashboard: bool = False, abort: Callable[[], str | None] | None = None,
            on_tick: Sequence[Callable[[Observer], None]] = (), hold: Callable[[], bool] | None = None) -> TeamResult:
    """Observe the team in ``options.namespace`` until a verdict (or ``abort()`` returns a reason).

    Each of ``on_tick`` runs with the observer after every poll (progress lines, fault schedules,
    recorders); while ``hold()`` is true a convergence verdict is held back; ``dashboard`` shows
    the live terminal view.  The exit code is the verdict's
    (:data:`~swarmpose.tools.verdicts.EXIT_BY_VERDICT`), 1 when aborted; the report has
    ``aborted`` then.
    """
    scenario = load_scenario(options.scenario_path) if options.scenario_path is not None else None
    conf = zconfig.client_config(list(options.connect), options.config_file, options.lease_ms,
                                 security=options.security)
    with zconfig.open_session(conf, "observer") as session:
        feed = TeamFeed(session, options.namespace)
        observer = Observer(feed, options, lambda meas: families.make_judge(meas, scenario))
        observer.hold = hold
        live = None
        if dashboard:
            from swarmpose.tools.observe.dashboard import Dashboard

            live = Dashboard().__enter__()
        verdict = reason = None
        heap = HeapTrimmer()
        try:
            while verdict is None:
                verdict = observer.poll()
                heap.maybe_trim(time.monotonic())
                for tick in on_tick:
                    tick(observer)
                if live is not None:
                    live.update(observer.snapshot())
                if abort is not None and verdict is None:
                    reason = abort()
                    if reason:
                        break
                if verdict is None:
                    time.sleep(options.period_s)
        finally:
            if live is not None:
                live.update(observer.snapshot())
                live.__exit__(None, None, None)
            report = observer.report()
            feed.close()
    if reason:
        report["aborted"] = reason
    judge = observer.judge
    graph = None if judge is None else dataclasses.replace(judge.graph, ids=judge.pose_ids)
    return TeamResult(EXIT_BY_VERDICT.get(verdict or "", 1), report, graph)


def _measure(report: dict[str, Any]) -> str:
    """The figure a team is judged by: its distance to the equilibrium, or a cost gap to the optimum."""
    value = report.get("distance_to_equilibrium")
    if not isinstance(value, float):
        return "distance n/a"
    if report.get("estimator") == "gauss-newton":
        note = " (≤ 0: at the centralized optimum)" if value <= 0 else ""
        return f"relative cost gap {value:.2e}{note}"
    return f"distance {value:.2e}"


def summary_line(report: dict[str, Any]) -> str:
    """One line: verdict, distance (or cost gap), agents, wall time, iterations."""
    it = report.get("iterations", {})
    iterations = ("n/a" if it.get("median") is None else
                  f"{it.get('min')}/{it.get('median'):g}/{it.get('max')} (min/median/max)")
    return (f"{report.get('verdict') or report.get('aborted', 'stopped')}: {_measure(report)}, "
            f"{report.get('alive')}/{report.get('agents')} alive, {report.get('wall_s', 0):.2f} s, "
            f"iterations {iterations}")


def status_line(observer: Observer) -> str:
    """The live progress of an observation: time, agents alive, what it is doing or the distance."""
    judge = observer.judge
    alive = len(observer.feed.alive_now())
    if judge is None:
        return f"{observer.elapsed():6.1f} s  {alive} alive  {observer.diagnosis()}"
    label = "gap" if judge.kind == "gauss-newton" else "distance"
    value = "…" if observer.distance is None else f"{observer.distance:.2e}"
    ks = [int(s["k"]) for s in observer.feed.status.values() if isinstance(s.get("k"), int)]
    median = f", iteration {sorted(ks)[len(ks) // 2]}" if ks else ""
    return f"{observer.elapsed():6.1f} s  {alive}/{len(judge.agents)} alive  {label} {value}{median}"
