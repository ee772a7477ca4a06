"""The restarted agent's resumption bookkeeping (:mod:`swarmpose.runtime.resume`), with stand-in replies."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from swarmpose.consensus.messages import decode_state, encode_state
from swarmpose.runtime.resume import NONE_HELD, PENDING, RESUMED, TIMED_OUT, Resumption, holder_of, holder_tag


@dataclass
class Bytes:
    data: bytes

    def to_bytes(self) -> bytes:
        return self.data


@dataclass
class Sample:
    payload: Bytes
    attachment: Bytes | None


@dataclass
class Err:
    payload: Bytes


@dataclass
class Reply:
    ok: Sample | None = None
    err: Err | None = None


def held(holder: int, k: int, stamp: float) -> Reply:
    payload = encode_state(2, 77, k, np.zeros(3), np.zeros(3), stamp)
    return Reply(ok=Sample(Bytes(payload), Bytes(holder_tag(holder))))


def nothing(holder: int) -> Reply:
    return Reply(err=Err(Bytes(holder_tag(holder))))


def resumption() -> tuple[Resumption, list[str]]:
    drops: list[str] = []
    return Resumption(2, [3, 1], lambda payload, key: decode_state(payload, key, 3)), drops


def test_no_answer_keeps_it_pending_and_the_deadline_times_it_out():
    r, drops = resumption()
    r.take(cast(Any, []), drops.append)
    r.take(cast(Any, [nothing(1)]), drops.append)
    assert r.outcome == PENDING and not r.settled and r.report()["answered"] == [1]
    r.time_out()
    assert r.report() == {"outcome": TIMED_OUT, "asked": [1, 3], "answered": [1], "held_by": [], "rounds": 2,
                          "source": None}


def test_every_neighbour_holding_nothing_settles_it_without_a_state():
    r, drops = resumption()
    r.take(cast(Any, [nothing(3), nothing(1)]), drops.append)
    assert r.outcome == NONE_HELD and r.best is None and drops == []


def test_the_newest_held_copy_wins_as_soon_as_one_holder_answers():
    r, drops = resumption()
    r.take(cast(Any, [held(1, 40, 100.0), held(3, 41, 100.5)]), drops.append)
    assert r.outcome == RESUMED and r.best.k == 41 and r.report()["held_by"] == [1, 3]
    r.time_out()  # settled stays settled
    assert r.outcome == RESUMED


def test_bad_copies_and_strangers_are_counted_and_never_taken():
    r, drops = resumption()
    garbage = Reply(ok=Sample(Bytes(b"\xc1"), Bytes(holder_tag(1))))
    stranger = held(9, 50, 200.0)
    untagged = Reply(ok=Sample(Bytes(encode_state(2, 77, 50, np.zeros(3), np.zeros(3), 200.0)), None))
    r.take(cast(Any, [garbage, stranger, untagged, nothing(3)]), drops.append)
    assert r.best is None and r.outcome == NONE_HELD  # 1 answered (badly), 3 holds nothing
    assert sorted(drops) == ["resume_msgpack", "resume_unknown_holder", "resume_unknown_holder"]


@given(st.integers(0, 10**11))
def test_holder_tag_round_trips(agent):
    assert holder_of(holder_tag(agent)) == agent


@given(st.binary(max_size=20))
def test_holder_of_never_raises(tag):
    value = holder_of(tag)
    assert value is None or value >= 0
