"""The terminal dashboard, rendered headless to text."""

from __future__ import annotations

from swarmpose.tools.observe.dashboard import render_text, sparkline
from swarmpose.tools.observe.observer import AgentRow, Snapshot


def _snapshot(agents: int, alive: int) -> Snapshot:
    rows = [AgentRow(id=a, alive=a < alive, iteration=100 + a, rate_hz=99.5, last_seen_ms=3.0 + a,
                     t_norm=1.0 + a / 10, x_norm=0.5, distance=10.0 ** (-6 - a % 5)) for a in range(agents)]
    return Snapshot(namespace="demo", total=agents, alive=alive, elapsed_s=12.3, distance=2.5e-7,
                    history=[0.0, -1.0, -2.0, -3.5, -5.0, -6.6], rows=rows,
                    diagnosis="measurements minimally consistent; Theorem 3 equilibrium known; tol 1e-06",
                    verdict=None, events=["   0.50s join agent 0", "   9.10s leave agent 4"])


def test_small_team_shows_every_agent_in_80x24():
    text = render_text(_snapshot(5, 4), width=80)
    lines = text.rstrip("\n").splitlines()
    assert len(lines) <= 24 and max(len(line) for line in lines) <= 80
    assert "alive 4/5" in lines[0] and "2.50e-07" in lines[0]
    body = "\n".join(lines)
    for a in range(5):
        assert f"\n {a} " in body or f"\n{a} " in body
    assert "leave agent 4" in body and "minimally consistent" in body


def test_large_team_shows_worst_agents_and_a_summary_line():
    snap = _snapshot(100, 97)
    text = render_text(snap, width=80)
    lines = text.rstrip("\n").splitlines()
    assert len(lines) <= 24 and max(len(line) for line in lines) <= 80
    summary = [line for line in lines if line.startswith("…")]
    assert summary and "88 more agents" in summary[0]
    # the dead agents and the worst distances come first
    table = "\n".join(lines[2:14])
    for dead in (97, 98, 99):
        assert str(dead) in table


def test_sparkline_rises_with_the_values():
    line = sparkline([0.0, 1.0, 2.0, 3.0])
    assert line[0] == "▁" and line[-1] == "█" and len(line) == 4
