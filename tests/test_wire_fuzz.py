"""Hostile and malformed input: the wire decoders and the neighbour table never raise,
reject everything invalid with a counted reason, and leave accepted state untouched.

The payload corpus mixes random bytes, truncations and bit flips of valid messages, wrong
types and shapes, NaN/Inf, huge containers and strings, wrong schema versions, ids that do
not match the key, and replays; its size and per-reason counts are printed (``-s``) and
asserted.
"""

from __future__ import annotations

import math
from collections import Counter

import msgpack
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmpose.consensus import messages
from swarmpose.consensus.robust import PairwiseTest
from swarmpose.runtime import wire
from swarmpose.runtime.neighbours import NeighbourTable
from swarmpose.tools.bench.agent import legacy_floats

CORPUS_SIZE = 100_000
KEY_ID = 3


def _valid_state(rng: np.random.Generator, k: int) -> bytes:
    return messages.encode_state(KEY_ID, 7, k, rng.normal(size=3), rng.normal(size=3), 1.7e9 + k)


def _valid_meas(rng: np.random.Generator, robust: PairwiseTest | None = None) -> bytes:
    from swarmpose.geometry import so3

    R = so3.random_rotations(rng, 2)
    return messages.encode_measurements(KEY_ID, 3, np.array([1, 4]), rng.normal(size=(2, 3)), R,
                                    estimator="consensus", mode="pose", law="21", consistency="pairwise",
                                    robust=robust)


def _hostile_maps(rng: np.random.Generator) -> list[bytes]:
    """Structured attacks on the state schema."""
    good = {"v": 1, "id": KEY_ID, "inc": 7, "k": 5, "t": [0.0, 1.0, 2.0], "x": [0.1, 0.2, 0.3], "stamp": 1.7e9}
    variants = [
        {**good, "v": 2}, {**good, "v": "1"}, {k: v for k, v in good.items() if k != "v"},
        {**good, "id": KEY_ID + 1}, {**good, "id": -1}, {**good, "id": 10**18},
        {**good, "t": [math.nan, 0.0, 0.0]}, {**good, "x": [math.inf, 0.0, 0.0]}, {**good, "stamp": math.nan},
        {**good, "t": [0.0, 1.0]}, {**good, "x": [[0.0], [1.0], [2.0]]}, {**good, "t": "abc"},
        {**good, "t": [True, 0.0, 0.0]}, {**good, "k": -5}, {**good, "k": 1.5}, {**good, "inc": None},
        {**good, "t": list(range(100000))}, {**good, "pad": "x" * 100000}, {"v": 1},
        [1, 2, 3], "state", 42, None, {**good, "x": {"a": 1}}, {1: 2},
    ]
    return [msgpack.packb(v) for v in variants]


def corpus(seed: int = 0) -> list[bytes]:
    """≥ 10⁵ random and mutated payloads."""
    rng = np.random.default_rng(seed)
    valid = ([_valid_state(rng, k) for k in range(50)] + [_valid_meas(rng) for _ in range(10)]
             + [_valid_meas(rng, PairwiseTest(0.3, 0.05, 16.8)) for _ in range(5)])
    out: list[bytes] = _hostile_maps(rng)
    while len(out) < CORPUS_SIZE:
        kind = rng.integers(5)
        base = valid[rng.integers(len(valid))]
        if kind == 0:
            out.append(rng.bytes(int(rng.integers(0, 200))))
        elif kind == 1:
            out.append(base[: int(rng.integers(0, len(base)))])
        elif kind == 2:
            b = bytearray(base)
            for _ in range(int(rng.integers(1, 4))):
                b[int(rng.integers(len(b)))] ^= 1 << int(rng.integers(8))
            out.append(bytes(b))
        elif kind == 3:
            b = bytearray(base)
            pos = int(rng.integers(len(b)))
            b[pos:pos] = rng.bytes(int(rng.integers(1, 16)))
            out.append(bytes(b))
        else:
            out.append(base + rng.bytes(int(rng.integers(1, 8))))
    return out


def test_decoders_survive_the_corpus_and_count_reasons(capsys):
    reasons: Counter[str] = Counter()
    accepted = 0
    for payload in corpus():
        for result in (messages.decode_state(payload, KEY_ID), messages.decode_measurements(payload, KEY_ID)):
            if isinstance(result, wire.Rejected):
                assert result.reason in wire.REASONS
                reasons[result.reason] += 1
            else:
                accepted += 1
                if isinstance(result, messages.State):
                    assert np.all(np.isfinite(result.t)) and np.all(np.isfinite(result.x))
                    assert result.id == KEY_ID and result.t.shape == (3,) and result.x.shape == (3,)
                else:
                    assert np.all(np.isfinite(result.t)) and result.R.shape[1:] == (3, 3)
    with capsys.disabled():
        print(f"\nwire fuzz: {CORPUS_SIZE} payloads × 2 decoders, accepted {accepted}, rejected {dict(reasons)}")
    assert sum(reasons.values()) + accepted == 2 * CORPUS_SIZE
    for reason in ("msgpack", "schema", "version", "type", "shape", "nonfinite", "id_mismatch"):
        assert reasons[reason] > 0, reason


def test_neighbour_table_state_is_unchanged_by_rejected_messages():
    rng = np.random.default_rng(1)
    table = NeighbourTable([KEY_ID], messages.decode_state)
    good = _valid_state(rng, 10)
    assert table.offer(KEY_ID, good)
    version, before = table.snapshot()
    rejected = 0
    for payload in corpus(seed=2)[:20000]:
        msg = messages.decode_state(payload, KEY_ID)
        accepted = table.offer(KEY_ID, payload)
        if not accepted:
            rejected += 1
            v, now = table.snapshot()
            assert v == version and now[KEY_ID] == before[KEY_ID]
        else:
            assert isinstance(msg, messages.State) and (msg.inc != 7 or msg.k >= 10)
            version, before = table.snapshot()
        assert np.all(np.isfinite(before[KEY_ID].t))
    counters = table.counters()
    assert sum(counters["dropped"].values()) == rejected and counters["received"] == 20001


def test_replayed_old_iterations_are_dropped_as_replays():
    rng = np.random.default_rng(3)
    table = NeighbourTable([KEY_ID], messages.decode_state)
    assert table.offer(KEY_ID, _valid_state(rng, 20))
    assert not table.offer(KEY_ID, _valid_state(rng, 5))
    assert table.offer(KEY_ID, _valid_state(rng, 20))  # the same iteration again: a republish
    assert table.counters()["dropped"] == {"replay": 1}
    assert not table.offer(KEY_ID + 1, messages.encode_state(KEY_ID + 1, 1, 1, np.zeros(3), np.zeros(3), 2e9))
    assert table.counters()["dropped"]["unknown_sender"] == 1


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=200, deadline=None)
@given(agent=st.integers(0, 2**31), inc=st.integers(0, 2**31), k=st.integers(0, 2**40),
       t=st.lists(finite, min_size=3, max_size=3), x=st.lists(finite, min_size=3, max_size=3), stamp=finite)
def test_state_round_trip(agent, inc, k, t, x, stamp):
    msg = messages.decode_state(messages.encode_state(agent, inc, k, np.array(t), np.array(x), stamp), agent)
    assert isinstance(msg, messages.State)
    assert (msg.id, msg.inc, msg.k, msg.stamp) == (agent, inc, k, stamp)
    assert msg.t.tolist() == t and msg.x.tolist() == x


@settings(max_examples=300, deadline=None)
@given(payload=st.binary(max_size=300) | st.builds(msgpack.packb, st.recursive(
    st.none() | st.booleans() | st.integers(-(2**63), 2**64 - 1) | st.floats() | st.text(max_size=20),
    lambda children: st.lists(children, max_size=5) | st.dictionaries(st.text(max_size=5), children, max_size=8),
    max_leaves=30)))
def test_decoders_never_raise(payload):
    for result in (messages.decode_state(payload, KEY_ID), messages.decode_measurements(payload, KEY_ID),
                   wire.decode_status(payload, KEY_ID)):
        assert isinstance(result, (wire.Rejected, messages.State, messages.MeasurementSet, dict))


class _Float(float):
    """A float subclass (msgpack never makes one; the value check must still treat it as before)."""


_entries = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-(2**64), 2**64), st.booleans(),
                     st.floats(min_value=1e307, max_value=1.7e308), st.just("1.0"), st.none(),
                     st.floats(allow_nan=False).map(_Float))


@settings(max_examples=500, deadline=None)
@given(value=st.one_of(st.lists(_entries, max_size=6), st.tuples(st.floats()), st.none()),
       length=st.integers(0, 6))
def test_hot_path_value_check_decides_as_the_numpy_one(value: object, length: int) -> None:
    """wire.floats (checks on the list) accepts and rejects exactly as the numpy check it replaced,
    with the same values: overflowing sums of finite entries, infinities, NaN, bools, ints, strings."""
    got, want = wire.floats(value, length), legacy_floats(value, length)
    if isinstance(want, wire.Rejected):
        assert got == want
    else:
        assert isinstance(got, np.ndarray) and got.dtype == np.float64
        np.testing.assert_array_equal(got, want)


def _meas_map(**extra: object) -> dict:
    """A valid meas reply as a map (the non-robust one unless ``extra`` adds keys)."""
    return {"v": 1, "id": KEY_ID, "dimension": 2, "estimator": "consensus", "mode": "pose", "law": "21",
            "consistency": "pairwise", "meas": [{"to": 1, "t": [1.0, 2.0], "R": [1.0, 0.0, 0.0, 1.0]}],
            "known_R": None, **extra}


def test_a_non_robust_meas_reply_is_byte_for_byte_as_before() -> None:
    payload = messages.encode_measurements(KEY_ID, 2, np.array([1]), np.array([[1.0, 2.0]]), np.eye(2)[None],
                                           estimator="consensus", mode="pose", law="21", consistency="pairwise")
    assert payload == msgpack.packb(_meas_map())
    decoded = messages.decode_measurements(payload, KEY_ID)
    assert isinstance(decoded, messages.MeasurementSet) and decoded.robust is None


@settings(max_examples=80, deadline=None)
@given(sigma_t=st.floats(1e-300, 1e300), sigma_r=st.floats(1e-300, 1e300), c2=st.floats(1e-300, 1e300))
def test_the_robust_field_round_trips(sigma_t: float, sigma_r: float, c2: float) -> None:
    test = PairwiseTest(sigma_t, sigma_r, c2)
    payload = messages.encode_measurements(KEY_ID, 2, np.array([1]), np.array([[1.0, 2.0]]), np.eye(2)[None],
                                           estimator="consensus", mode="pose", law="21", consistency="pairwise",
                                           robust=test)
    decoded = messages.decode_measurements(payload, KEY_ID)
    assert isinstance(decoded, messages.MeasurementSet) and decoded.robust == test


_robust_values = st.one_of(
    st.lists(st.one_of(st.floats(), st.integers(-(2**63), 2**64 - 1), st.booleans(), st.none(), st.text(max_size=3)),
             max_size=5),
    st.floats(), st.none(), st.text(max_size=5), st.dictionaries(st.text(max_size=3), st.floats(), max_size=3))


def _acceptable(value: object) -> bool:
    """Three positive finite numbers (ints allowed, bools not): what the decoder must accept, only that."""
    return (isinstance(value, list) and len(value) == 3
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0
                    for v in value))


@settings(max_examples=400, deadline=None)
@given(value=_robust_values)
def test_hostile_robust_fields_are_rejected_with_a_reason(value: object) -> None:
    decoded = messages.decode_measurements(msgpack.packb(_meas_map(robust=value)), KEY_ID)
    if _acceptable(value):
        assert isinstance(decoded, messages.MeasurementSet) and decoded.robust is not None
        got = decoded.robust
        assert isinstance(value, list)
        assert [got.sigma_t, got.sigma_r, got.threshold] == [float(v) for v in value]
    else:
        assert isinstance(decoded, wire.Rejected) and decoded.reason in wire.REASONS
