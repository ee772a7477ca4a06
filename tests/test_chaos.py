"""The soak's seeded chaos: reproducible, never more agents down than allowed, never neighbours down
together or right after each other, every fault undone before the next one, and a schedule that
``spawn``'s own reader accepts."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmpose.errors import SwarmposeError
from swarmpose.tools.bench.chaos import UNDO_FRACTION, ChaosPlan, chaos_episodes, schedule_events
from swarmpose.tools.bench.soak import SoakBench, agent_neighbours
from swarmpose.tools.launch.fault_schedule import load_schedule
from swarmpose.tools.scenarios import generators


def _team(agents: int, seed: int) -> dict[int, set[int]]:
    return agent_neighbours(generators.random_geometric(agents, seed=seed))


def test_the_same_seed_gives_the_same_episodes_and_another_seed_others():
    team = _team(20, 1)
    plan = ChaosPlan(duration_s=600, warmup_s=30, period_s=6, seed=4)
    assert chaos_episodes(team, plan) == chaos_episodes(team, plan)
    other = chaos_episodes(team, ChaosPlan(duration_s=600, warmup_s=30, period_s=6, seed=5))
    assert other != chaos_episodes(team, plan)


def test_a_ten_minute_plan_has_every_kind_at_its_period():
    episodes = chaos_episodes(_team(20, 1), ChaosPlan(duration_s=600, warmup_s=30, period_s=6, router_every=10))
    assert len(episodes) == 95  # (600 - 30) / 6, each with a whole period before the end
    assert [e.at for e in episodes] == [30 + 6 * k for k in range(95)]
    kinds = [e.kind for e in episodes]
    assert [k for k, kind in enumerate(kinds) if kind == "router"] == list(range(9, 95, 10))
    assert kinds.count("kill") > 20 and kinds.count("stop") > 20


@settings(max_examples=60, deadline=None)
@given(agents=st.integers(3, 24), team_seed=st.integers(0, 50), seed=st.integers(0, 10**6),
       max_down=st.integers(1, 4), period=st.floats(1.0, 20.0), router_every=st.integers(0, 6))
def test_faults_never_exceed_max_down_and_each_is_undone_before_the_next(agents, team_seed, seed, max_down, period,
                                                                         router_every):
    team = _team(agents, team_seed)
    max_down = min(max_down, agents - 1)
    plan = ChaosPlan(duration_s=40 * period, warmup_s=period, period_s=period, max_down=max_down,
                     router_every=router_every, seed=seed)
    episodes = chaos_episodes(team, plan)
    assert episodes
    previous: tuple[int, ...] = ()
    for e, later in zip(episodes, [*episodes[1:], None], strict=True):
        low, high = UNDO_FRACTION
        assert low * period <= e.undo_at - e.at <= high * period
        assert e.undo_at < (later.at if later else plan.duration_s)
        if e.kind == "router":
            assert e.agents == ()
            previous = ()
            continue
        assert e.kind in ("kill", "stop") and 1 <= len(e.agents) <= max_down
        assert not any(team[a] & set(e.agents) for a in e.agents)  # never two neighbours down together
        assert not set(e.agents) & set(previous)
        previous = e.agents
    # replaying the schedule: never more than max_down agents, nor the router and an agent, down at once
    down: set[object] = set()
    for event in schedule_events(episodes):
        target = event.get("agent", "router")
        if event["action"] in ("kill", "stop", "kill-router"):
            assert target not in down
            down.add(target)
        else:
            down.remove(target)
        assert len(down) <= max_down and ("router" not in down or len(down) == 1)
    assert down == set()


def test_agents_of_an_episode_avoid_the_last_ones_neighbours_where_the_team_allows():
    team = _team(20, 1)
    episodes = [e for e in chaos_episodes(team, ChaosPlan(600, 30, 6, router_every=0)) if e.agents]
    for before, after in zip(episodes, episodes[1:], strict=False):
        near = set(before.agents).union(*(team[a] for a in before.agents))
        assert not set(after.agents) & near


def test_the_schedule_is_one_that_spawn_reads(tmp_path):
    team = _team(8, 2)
    episodes = chaos_episodes(team, ChaosPlan(120, 5, 4, seed=3, router_every=3))
    path = tmp_path / "faults.json"
    path.write_text(json.dumps(schedule_events(episodes)))
    events = load_schedule(str(path), sorted(team))
    assert len(events) == sum(2 * max(len(e.agents), 1) for e in episodes)
    assert {e.action for e in events} == {"kill", "restart", "stop", "cont", "kill-router", "restart-router"}


def test_plans_without_room_for_a_fault_or_with_too_many_agents_down_are_refused():
    with pytest.raises(SwarmposeError, match="no room for a fault"):
        ChaosPlan(duration_s=30, warmup_s=30, period_s=6).starts()
    with pytest.raises(SwarmposeError, match="--max-down 5"):
        chaos_episodes(_team(5, 1), ChaosPlan(60, 5, 5, max_down=5))
    with pytest.raises(SwarmposeError, match="no room"):
        SoakBench(minutes=0.5)  # the default 30 s warm-up + a 6 s period do not fit in 30 s


def test_the_cli_refuses_conflicting_flags_as_a_usage_error(run_cli):
    code, _, err = run_cli("bench", "soak", "--minutes", "0.4")
    assert code == 2 and "no room for a fault after a warm-up of 30 s" in err
    code, _, err = run_cli("bench", "soak", "--agents", "4", "--max-down", "4")
    assert code == 2 and "--max-down 4: expected fewer than --agents 4" in err
    code, _, err = run_cli("bench", "soak", "--minutes", "0")
    assert code == 2 and "--minutes" in err
