"""``observe``: open a session, watch a team until a verdict, return it with the report."""

from __future__ import annotations

import time
from collections.abc import Callable

from swarmpose import families
from swarmpose.problem.scenario import load_scenario
from swarmpose.runtime import zconfig
from swarmpose.tools.observe.feed import TeamFeed
from swarmpose.tools.observe.observer import ObserveOptions, Observer
from swarmpose.tools.verdicts import EXIT_BY_VERDICT, TeamResult


def observe(options: ObserveOptions, dashboard: bool = False, abort: Callable[[], str | None] | None = None,
            on_tick: Callable[[Observer], None] | None = None, hold: Callable[[], bool] | None = None) -> TeamResult:
    """Observe the team in ``options.namespace`` until a verdict (or ``abort()`` returns a reason).

    ``on_tick(observer)`` runs every poll; while ``hold()`` is true a convergence verdict is held
    back; ``dashboard`` shows the live terminal view.  The exit code is the verdict's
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
        try:
            while verdict is None:
                verdict = observer.poll()
                if on_tick is not None:
                    on_tick(observer)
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
    return TeamResult(EXIT_BY_VERDICT.get(verdict or "", 1), report)


def summary_line(report: dict) -> str:
    """One line: verdict, distance, agents, wall time, iterations."""
    it = report.get("iterations", {})
    dist = report.get("distance_to_equilibrium")
    dist_s = f"{dist:.2e}" if isinstance(dist, float) else "n/a"
    return (f"{report.get('verdict') or report.get('aborted', 'stopped')}: distance {dist_s}, "
            f"{report.get('alive')}/{report.get('agents')} alive, {report.get('wall_s', 0):.2f} s, "
            f"iterations {it.get('min')}/{it.get('median')}/{it.get('max')} (min/median/max)")
