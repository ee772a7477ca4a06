"""``swarmpose bench agent``'s in-process part: figures present and positive, and the fast and the
reference path of one agent agree."""

from __future__ import annotations

from swarmpose.tools.bench.agent import AgentBench, bench_agent


def test_in_process_figures_and_agreement() -> None:
    doc = bench_agent(AgentBench(degree=4, iterations=50, team=0))
    part = doc["in_process"]
    assert set(part["cpu_us_per_iteration"]) == {"receive", "snapshot", "step", "encode", "iteration"}
    assert all(v > 0 for v in part["cpu_us_per_iteration"].values())
    assert part["max_abs_difference_fast_vs_reference"] < 1e-12
    assert "team" not in doc and len(doc["load_before"]) == 3
