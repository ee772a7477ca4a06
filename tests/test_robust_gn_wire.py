"""The gauss-newton state's optional ``robust`` map on the wire: the plain message is byte for byte
what it was, robust fields round-trip, and malformed ones are rejected with a counted reason."""

from __future__ import annotations

import math

import msgpack
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmpose.gauss_newton.messages import PoseState, RobustFields, decode_pose_state, encode_pose_state
from swarmpose.runtime import wire

KEY = 5
IDS = np.array([3, 4])
T = np.arange(6, dtype=float).reshape(2, 3)
R = np.stack([np.eye(3), np.eye(3)])


def fields(n: int = 2, w: float = 0.25) -> RobustFields:
    return RobustFields(stage=4, ready=True, done=False, value=17.5, hops=3, previous=1.0,
                        wi=np.arange(n), wj=np.arange(n) + 10, w=np.full(n, w), wp=np.ones(n))


def test_plain_state_bytes_are_unchanged() -> None:
    old = msgpack.packb({"v": wire.VERSION, "id": KEY, "inc": 2, "k": 7, "stamp": 1.5, "phase": "gauss-newton",
                         "settled": False, "ids": [3, 4], "t": T.ravel().tolist(), "R": R.ravel().tolist()})
    assert encode_pose_state(KEY, 2, 7, 1.5, "gauss-newton", False, IDS, T, R) == old
    msg = decode_pose_state(old, KEY)
    assert isinstance(msg, PoseState) and msg.robust is None


@settings(max_examples=100, deadline=None)
@given(stage=st.integers(0, 2**31), hops=st.integers(0, 2**20), ready=st.booleans(), done=st.booleans(),
       value=st.floats(allow_nan=False, allow_infinity=False), weights=st.lists(st.floats(0.0, 1.0), max_size=6))
def test_robust_fields_round_trip(stage: int, hops: int, ready: bool, done: bool, value: float,
                                  weights: list[float]) -> None:
    n = len(weights)
    sent = RobustFields(stage=stage, ready=ready, done=done, value=value, hops=hops, previous=-value,
                        wi=np.arange(n), wj=np.arange(n) + 1, w=np.array(weights), wp=np.array(weights[::-1]))
    msg = decode_pose_state(encode_pose_state(KEY, 0, 1, 0.0, "gauss-newton", True, IDS, T, R, sent), KEY)
    assert isinstance(msg, PoseState) and msg.robust is not None
    got = msg.robust
    assert (got.stage, got.hops, got.ready, got.done, got.value, got.previous) == (stage, hops, ready, done, value,
                                                                                   -value)
    assert got.wi.tolist() == list(range(n)) and got.w.tolist() == weights and got.wp.tolist() == weights[::-1]


def _with(**change: object) -> bytes:
    good = msgpack.unpackb(encode_pose_state(KEY, 0, 1, 0.0, "gauss-newton", True, IDS, T, R, fields()))
    good["robust"].update(change)
    return msgpack.packb(good)


def test_malformed_robust_maps_are_rejected() -> None:
    cases = {
        "schema": [msgpack.packb({**msgpack.unpackb(_with()), "robust": [1, 2]}),
                   msgpack.packb({**msgpack.unpackb(_with()), "robust": {"stage": 1}})],
        "type": [_with(stage=-1), _with(stage=1.5), _with(hops=True), _with(ready=1), _with(done="no"),
                 _with(wi=[-1, 2]), _with(wj="ab")],
        "nonfinite": [_with(value=math.nan), _with(previous=math.inf), _with(w=[0.5, math.nan])],
        "shape": [_with(wi=[1]), _with(w=[0.5]), _with(wp=[0.5, 1.5]), _with(w=[-0.1, 0.0])],
    }
    for reason, payloads in cases.items():
        for payload in payloads:
            got = decode_pose_state(payload, KEY)
            assert isinstance(got, wire.Rejected) and got.reason == reason, (reason, got)


def test_mutated_robust_states_never_raise() -> None:
    rng = np.random.default_rng(0)
    base = encode_pose_state(KEY, 0, 1, 0.0, "gauss-newton", True, IDS, T, R, fields(5))
    accepted = 0
    for _ in range(20000):
        b = bytearray(base)
        for _ in range(int(rng.integers(1, 4))):
            b[int(rng.integers(len(b)))] ^= 1 << int(rng.integers(8))
        got = decode_pose_state(bytes(b), KEY)
        if isinstance(got, wire.Rejected):
            assert got.reason in wire.REASONS
        else:
            accepted += 1
            assert isinstance(got, PoseState)
            if got.robust is not None:
                r = got.robust
                assert r.w.size == r.wi.size == r.wj.size == r.wp.size
                assert np.all((r.w >= 0) & (r.w <= 1)) and np.all((r.wp >= 0) & (r.wp <= 1))
                assert math.isfinite(r.value) and math.isfinite(r.previous)
    assert 0 < accepted < 20000
