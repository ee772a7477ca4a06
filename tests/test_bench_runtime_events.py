"""``bench runtime``'s leave-event summary: how many leave events came together (no processes)."""

from __future__ import annotations

from swarmpose.tools.bench.runtime import _most_at_once


def test_most_events_within_a_second_of_each_other() -> None:
    events = [{"t": t, "event": "leave", "agent": a} for a, t in enumerate((0.0, 0.5, 0.9, 3.0, 3.2, 3.9, 4.0))]
    events.append({"t": 0.2, "event": "join", "agent": 9})
    assert _most_at_once(events, "leave") == 4  # 3.0, 3.2, 3.9, 4.0 (the window is closed); joins do not count
    assert _most_at_once(events, "leave", within_s=0.05) == 1
    assert _most_at_once(events, "join") == 1 and _most_at_once([], "leave") == 0
