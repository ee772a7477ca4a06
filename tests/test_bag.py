"""ROS 2 bags of a team (tools/formats/bag.py), read back by an independent reader: rosbags, with the
ROS 2 Jazzy message definitions it ships (the bag is written by mcap-ros2-support)."""

from __future__ import annotations

import tempfile
from pathlib import Path
from types import SimpleNamespace
from typing import Any, cast

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from swarmpose.errors import SwarmposeError
from swarmpose.geometry import so2, so3
from swarmpose.problem.scenario import save_scenario
from swarmpose.tools.formats.bag import (
    DISTANCE_TOPIC,
    MAX_STAMP_NS,
    POSES_TOPIC,
    SCHEMAS,
    TF_TOPIC,
    TOPIC_TYPES,
    BagRecorder,
    TeamBag,
)
from swarmpose.tools.launch.processes import ProcessGroup, free_port
from swarmpose.tools.observe.history import ThinnedHistory
from swarmpose.tools.observe.observer import ObserveOptions, Observer
from swarmpose.tools.observe.watch import observe
from swarmpose.tools.scenarios.generators import paper_ring
from tests.runtime_helpers import unique_namespace
from tests.team_helpers import simulated_team

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def rotation_of(q: np.ndarray) -> np.ndarray:
    """The rotation matrix of a unit quaternion (x, y, z, w), written out (not scipy's)."""
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def read_bag(path: Path) -> tuple[dict[str, int], dict[str, list[tuple[int, Any]]]]:
    """(messages per topic as the bag's index counts them, every message per topic in log-time order)."""
    with AnyReader([path], default_typestore=TYPESTORE) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        messages: dict[str, list[tuple[int, Any]]] = {topic: [] for topic in counts}
        for connection, stamp, raw in reader.messages():
            messages[connection.topic].append((stamp, reader.deserialize(raw, connection.msgtype)))
    assert types == {topic: TOPIC_TYPES[topic] for topic in counts}
    return counts, messages


def check_pose(position: Any, orientation: Any, t: np.ndarray, R: np.ndarray) -> None:
    """A message's position and orientation are the pose ``(t, R)`` (2-D: z = 0, yaw about z)."""
    d = len(t)
    xyz = np.array([position.x, position.y, position.z])
    q = np.array([orientation.x, orientation.y, orientation.z, orientation.w])
    assert np.abs(xyz[:d] - t).max() <= 1e-12 and (d == 3 or xyz[2] == 0.0)
    assert abs(np.linalg.norm(q) - 1.0) <= 1e-12 and q[3] >= 0.0
    if d == 3:
        assert np.abs(rotation_of(q) - R).max() <= 1e-12
    else:  # closed form of a rotation by θ about z: (0, 0, sin θ/2, cos θ/2), up to sign
        half = 0.5 * so2.log(R)
        assert np.abs(q - np.sign(np.cos(half) or 1.0) * np.array([0, 0, np.sin(half), np.cos(half)])).max() <= 1e-12


def check_update(messages: dict[str, list[tuple[int, Any]]], k: int, stamp_ns: int, ids: list[int], t: np.ndarray,
                 R: np.ndarray, distance: float) -> None:
    """Message set ``k`` of a bag is the update ``(stamp_ns, ids, t, R, distance)``."""
    (s1, poses), (s2, tf), (s3, dist) = (messages[topic][k] for topic in (POSES_TOPIC, TF_TOPIC, DISTANCE_TOPIC))
    assert s1 == s2 == s3 == stamp_ns
    assert poses.header.frame_id == "map" and len(poses.poses) == len(ids) == len(tf.transforms)
    assert poses.header.stamp.sec * 1_000_000_000 + poses.header.stamp.nanosec == stamp_ns
    for n, (a, pose, transform) in enumerate(zip(ids, poses.poses, tf.transforms, strict=True)):
        check_pose(pose.position, pose.orientation, t[n], R[n])
        assert transform.header.frame_id == "map" and transform.child_frame_id == f"pose_{a}"
        assert transform.header.stamp == poses.header.stamp
        check_pose(transform.transform.translation, transform.transform.rotation, t[n], R[n])
    assert dist.data == distance


def test_the_schemas_are_the_ros2_message_definitions() -> None:
    """The definitions the bag carries parse to exactly the fields of ROS 2's own types."""
    for name, text in SCHEMAS.items():
        for typename, fields in get_types_from_msg(text, name).items():
            assert fields == TYPESTORE.fielddefs[typename], typename


@settings(max_examples=25, deadline=None)
@given(dimension=st.sampled_from([2, 3]), n=st.integers(1, 6), updates=st.integers(1, 3),
       seed=st.integers(0, 2**32 - 1), start=st.integers(0, MAX_STAMP_NS - 4 * 10**9))
def test_a_random_team_reads_back_exactly(dimension: int, n: int, updates: int, seed: int, start: int) -> None:
    rng = np.random.default_rng(seed)
    ids = sorted(int(a) for a in rng.choice(10**6, size=n, replace=False))
    rots = so3 if dimension == 3 else so2
    stamps = start + np.cumsum(rng.integers(1, 10**9, size=updates))
    written = [(int(stamps[k]), rng.normal(0, 100, (n, dimension)), rots.random_rotations(rng, n),
                float(10.0 ** rng.uniform(-12, 2))) for k in range(updates)]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "team.mcap"
        with TeamBag(path) as bag:
            for stamp, t, R, distance in written:
                bag.write(stamp, ids, t, R, distance)
        counts, messages = read_bag(path)
    assert counts == {POSES_TOPIC: updates, TF_TOPIC: updates, DISTANCE_TOPIC: updates}
    assert {topic: len(m) for topic, m in messages.items()} == counts
    for k, (stamp, t, R, distance) in enumerate(written):
        check_update(messages, k, stamp, ids, t, R, distance)


def test_no_distance_writes_no_distance_message(tmp_path: Path) -> None:
    with TeamBag(tmp_path / "team.mcap") as bag:
        bag.write(5, [0], np.zeros((1, 3)), np.eye(3)[None], None)
    counts, _ = read_bag(tmp_path / "team.mcap")
    assert counts == {POSES_TOPIC: 1, TF_TOPIC: 1}


def test_bad_updates_are_one_line_errors(tmp_path: Path) -> None:
    with TeamBag(tmp_path / "team.mcap") as bag:
        with pytest.raises(SwarmposeError, match="outside a ROS 2 time"):
            bag.write(MAX_STAMP_NS, [0], np.zeros((1, 3)), np.eye(3)[None], 1.0)
        with pytest.raises(SwarmposeError, match="2 pose ids for 1 translations"):
            bag.write(0, [0, 1], np.zeros((1, 3)), np.eye(3)[None], 1.0)
    with pytest.raises(SwarmposeError, match="cannot write"):
        TeamBag(tmp_path / "no-such-folder" / "team.mcap")


def fake_observer(judge: Any, estimates: dict[int, Any]) -> SimpleNamespace:
    """What :class:`BagRecorder` reads of an :class:`Observer` (its clock stands at 0)."""
    return SimpleNamespace(judge=judge, estimates=estimates, history=ThinnedHistory(8, 8), distance=None,
                           elapsed=lambda: 0.0)


def test_the_recorder_writes_one_set_per_evaluation_of_the_whole_team(tmp_path: Path) -> None:
    """Of a simulated paper ring: ticks without a new evaluation, or before every agent's estimate
    is in, write nothing; each new evaluation is one message set at its own time."""
    judge, estimates, _ = simulated_team(paper_ring(5, seed=1))
    fake = fake_observer(None, {})
    observer = cast(Observer, fake)
    epoch = 1_700_000_000 * 10**9
    with BagRecorder(tmp_path / "run.mcap", epoch_ns=epoch) as recorder:
        recorder.tick(observer)  # no judge yet
        fake.judge, fake.estimates = judge, {a: estimates[a] for a in judge.agents[:3]}
        fake.history.append(0.5, -1.0)
        recorder.tick(observer)  # the history grew, but two agents are missing
        fake.estimates = estimates
        for seconds in (1.25, 1.5):
            fake.history.append(seconds, -2.0)
            fake.distance = 10.0 ** -seconds
            recorder.tick(observer)
            recorder.tick(observer)  # no new evaluation: nothing written
    assert recorder.written == 2
    counts, messages = read_bag(tmp_path / "run.mcap")
    assert counts == {POSES_TOPIC: 2, TF_TOPIC: 2, DISTANCE_TOPIC: 2}
    t, R = judge.poses(estimates)
    for k, seconds in enumerate((1.25, 1.5)):
        check_update(messages, k, epoch + int(seconds * 1e9), judge.agents, t, R, 10.0 ** -seconds)


def test_the_recorder_keeps_at_most_one_set_a_period(tmp_path: Path) -> None:
    """With ``period_s`` 1, evaluations at 0, 0.5, 0.99, 1.0, 2.5 s of the observer's clock keep 0, 1.0, 2.5."""
    judge, estimates, _ = simulated_team(paper_ring(5, seed=1))
    fake = fake_observer(judge, estimates)
    fake.distance = 1e-3
    with BagRecorder(tmp_path / "run.mcap", epoch_ns=0, period_s=1.0) as recorder:
        for seconds in (0.0, 0.5, 0.99, 1.0, 2.5):
            fake.history.append(seconds, -3.0)
            recorder.tick(cast(Observer, fake))
    _, messages = read_bag(tmp_path / "run.mcap")
    assert [s for s, _ in messages[POSES_TOPIC]] == [0, 10**9, 25 * 10**8]


def test_the_recorder_of_a_gauss_newton_team_names_poses_by_pose_id(tmp_path: Path) -> None:
    judge, estimates, _ = simulated_team(paper_ring(4, seed=2), "gauss-newton")
    fake = fake_observer(judge, estimates)
    fake.history.append(2.0, -7.0)
    fake.distance = 1e-7
    with BagRecorder(tmp_path / "gn.mcap", epoch_ns=0) as recorder:
        recorder.tick(cast(Observer, fake))
    _, messages = read_bag(tmp_path / "gn.mcap")
    t, R = judge.poses(estimates)
    check_update(messages, 0, 2 * 10**9, [0, 1, 2, 3], t, R, 1e-7)


@pytest.mark.processes
def test_a_real_observation_is_recorded(tmp_path: Path) -> None:
    """Five agent processes and the observer with the recorder as its on_tick: the bag holds one set
    per evaluation, the last one being the report's estimates and distance."""
    save_scenario(paper_ring(5, seed=1), tmp_path / "ring.json")
    ns, endpoint = unique_namespace(), f"tcp/127.0.0.1:{free_port()}"
    with ProcessGroup(str(tmp_path / "logs")) as group:
        router = group.start("router", ["router", "--listen", endpoint])
        group.wait_for_line(router, "listening on", 15)
        for a in range(5):
            group.start(f"agent-{a}", ["agent", "--scenario", str(tmp_path / "ring.json"), "--id", str(a),
                                       "--connect", endpoint, "--namespace", ns])
        with BagRecorder(tmp_path / "run.mcap") as recorder:
            result = observe(ObserveOptions(namespace=ns, connect=(endpoint,), timeout_s=60, expected_agents=5),
                             abort=lambda: ", ".join(c.tail(2) for c in group.crashed()) or None,
                             on_tick=[recorder.tick])
    report = result.report
    assert result.exit_code == 0, report.get("aborted")
    counts, messages = read_bag(tmp_path / "run.mcap")
    assert counts == dict.fromkeys((POSES_TOPIC, TF_TOPIC, DISTANCE_TOPIC), recorder.written)
    assert recorder.written >= 1
    stamps = [s for s, _ in messages[POSES_TOPIC]]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    t = np.array([e["t"] for e in report["estimates"]])
    R = so3.exp(np.array([e["x"] for e in report["estimates"]]))
    check_update(messages, -1, stamps[-1], [0, 1, 2, 3, 4], t, R, report["distance_to_equilibrium"])
