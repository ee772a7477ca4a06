"""Agent state files (:mod:`swarmpose.runtime.state_file`): written whole, read back exactly, and
refused with one line naming the file when they are not this agent's."""

from __future__ import annotations

import base64
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from swarmpose.consensus.messages import decode_state, encode_state
from swarmpose.errors import SwarmposeError
from swarmpose.runtime.state_file import FORMAT, StateStore, fingerprint, load_state, state_path

DIGEST = fingerprint("ConsensusEstimator", b"meas of agent 2")


def decode(payload: bytes, key: int) -> Any:
    return decode_state(payload, key, 3)


def saved_file(tmp_path: Path, k: int = 7) -> Path:
    path = state_path(tmp_path, 2)
    store = StateStore(path, 2, DIGEST)
    state = encode_state(2, 99, k, np.array([1.0, 2.0, 3.0]), np.array([0.1, 0.2, 0.3]), 123.5)
    store.save(99, k, 123.5, state, None, {"received": 40, "bytes": 3800, "dropped": {"replay": 2},
                                           "injected_loss": 1})
    store.close()
    return path


def test_a_saved_state_is_read_back_exactly(tmp_path):
    saved = load_state(saved_file(tmp_path), 2, DIGEST, decode)
    assert saved is not None and saved.restore is saved.state
    assert saved.state.k == 7 and saved.state.inc == 99 and saved.state.stamp == 123.5
    assert saved.state.t.tolist() == [1.0, 2.0, 3.0] and saved.state.x.tolist() == [0.1, 0.2, 0.3]
    assert saved.counters == {"received": 40, "bytes": 3800, "dropped": {"replay": 2}, "injected_loss": 1}


def test_no_file_is_a_fresh_start(tmp_path):
    assert load_state(state_path(tmp_path, 2), 2, DIGEST, decode) is None


@pytest.mark.parametrize(("change", "reason"), [
    ({"format": "swarmpose-agent-state/0"}, "format 'swarmpose-agent-state/0', this agent reads"),
    ({"agent": 3}, "written by agent 3, this is agent 2"),
    ({"fingerprint": fingerprint("ConsensusEstimator", b"other team")}, "other measurements or settings"),
    ({"state": "not base64!"}, "field 'state': not valid base64"),
    ({"state": base64.b64encode(b"\x01\x02").decode()}, "field 'state': the message does not decode"),
    ({"counters": []}, "field 'counters': not an object"),
])
def test_a_file_that_is_not_this_agents_is_refused_with_its_name_and_why(tmp_path, change, reason):
    path = saved_file(tmp_path)
    doc = json.loads(path.read_text())
    doc.update(change)
    path.write_text(json.dumps(doc))
    with pytest.raises(SwarmposeError) as err:
        load_state(path, 2, DIGEST, decode)
    message = str(err.value)
    assert message.startswith(f"{path}: ") and reason in message and "\n" not in message


def test_the_fingerprint_separates_estimators_and_data():
    assert len({fingerprint("A", b"x"), fingerprint("B", b"x"), fingerprint("A", b"y")}) == 3


@settings(max_examples=200, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.one_of(st.binary(max_size=300),
                 st.dictionaries(st.sampled_from(["format", "agent", "fingerprint", "state", "estimate", "counters"]),
                                 st.one_of(st.none(), st.integers(), st.text(max_size=20), st.just(FORMAT),
                                           st.just(DIGEST), st.just(2)), max_size=6)
                 .map(lambda d: json.dumps(d).encode())))
def test_any_file_is_read_or_refused_in_one_line(tmp_path, raw):
    path = tmp_path / "agent-2.json"
    path.write_bytes(raw)
    try:
        load_state(path, 2, DIGEST, decode)
    except SwarmposeError as exc:
        assert str(exc).startswith(str(path)) and "\n" not in str(exc)


def test_fsync_at_most_once_a_period(tmp_path, monkeypatch):
    import swarmpose.runtime.state_file as state_file

    calls: list[bool] = []
    monkeypatch.setattr(state_file, "write_atomically", lambda path, data, fsync=True: calls.append(fsync))
    now = [0.0]
    store = StateStore(state_path(tmp_path, 2), 2, DIGEST, clock=lambda: now[0])
    for step in range(25):  # 100 Hz for a quarter second, then 2.5 s more at 10 Hz
        now[0] = step * 0.01
        store.save(1, step, 0.0, b"s", None, {})
    for step in range(25):
        now[0] = 0.25 + step * 0.1
        store.save(1, 25 + step, 0.0, b"s", None, {})
    store.close()
    assert calls[0] and calls[-1]  # the first save and the clean shutdown
    assert sum(calls[:-1]) == 3  # at t = 0, 1.05 and 2.05 of 0 … 2.65 s: one fsync a second at most


def test_the_block_method_takes_its_poses_back_only_from_all_of_them_in_gauss_newton():
    from swarmpose.gauss_newton.block.estimator import BlockEstimator
    from swarmpose.gauss_newton.messages import decode_pose_state, encode_pose_state
    from swarmpose.gauss_newton.phases import GAUSS_NEWTON, ROTATION
    from tests.test_gauss_newton_team import trajectory_team

    local = trajectory_team()[0].locals[1]
    moved_t = local.initial_t + 0.25  # saved poses that differ from the initial estimate
    def saved(phase: str, ids: np.ndarray) -> Any:
        slots = local.own_slots(ids)
        payload = encode_pose_state(local.agent, 0, 42, 0.0, phase, True, ids, moved_t[slots], local.initial_R[slots])
        return decode_pose_state(payload, local.agent, local.dimension)

    separators = np.unique(np.concatenate(list(local.sends.values())))
    for phase, ids in ((GAUSS_NEWTON, separators), (ROTATION, local.poses)):  # not all poses / chordal start
        fresh = BlockEstimator(local)
        fresh.resume(saved(phase, ids))
        assert fresh.gn.phase == ROTATION and fresh.gn.version == 0
        assert np.array_equal(fresh.gn.estimate()[0], local.initial_t)
    restored = BlockEstimator(local)
    restored.resume(saved(GAUSS_NEWTON, local.poses))
    t, R = restored.gn.estimate()
    assert restored.gn.phase == GAUSS_NEWTON and restored.gn.version == 42 and not restored.gn.settled
    assert np.array_equal(t, moved_t) and np.array_equal(R, local.initial_R)
