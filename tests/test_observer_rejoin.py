"""An observer forgets what an agent published before it left: after the agent joins again, its
estimate is the one it publishes from then on (a restarted agent publishes only once its start-up
round has settled what it resumes from) — a real router and real Zenoh sessions on loopback."""

from __future__ import annotations

import time

import numpy as np
import pytest

from swarmpose.consensus.messages import State, decode_state, encode_state
from swarmpose.runtime import zconfig
from swarmpose.runtime.wire import Rejected
from swarmpose.tools.launch.processes import ProcessGroup, free_port
from swarmpose.tools.observe.feed import TeamFeed
from tests.runtime_helpers import eventually, unique_namespace

pytestmark = pytest.mark.processes


def test_a_rejoined_agent_counts_from_its_first_publication_after_the_join(tmp_path):
    ns = unique_namespace()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    prefix = zconfig.namespace_prefix(ns)

    def decode(payload: bytes, agent: int) -> State | Rejected:
        return decode_state(payload, agent, 3)

    def held() -> dict[int, np.ndarray]:
        return {a: s.t for a, (s, _) in feed.states(decode).items()}

    with ProcessGroup(str(tmp_path / "logs")) as group:
        router = group.start("router", ["router", "--listen", endpoint])
        group.wait_for_line(router, "listening on", 15)
        config = zconfig.client_config([endpoint])
        with zconfig.open_session(config, "agent 7") as agent, zconfig.open_session(config, "observer") as observer:
            feed = TeamFeed(observer, ns)
            publisher = agent.declare_publisher(f"{prefix}/agent/7/state")
            token = agent.liveliness().declare_token(f"{prefix}/alive/7")
            assert eventually(lambda: 7 in feed.alive_now(), 15.0)
            publisher.put(encode_state(7, 1, 40, np.full(3, 1.0), np.zeros(3), time.time()))
            assert eventually(lambda: 7 in held(), 15.0)

            token.undeclare()
            assert eventually(lambda: 7 not in feed.alive_now(), 15.0)
            assert 7 in held()  # a departed agent's last estimate is still shown ...
            token = agent.liveliness().declare_token(f"{prefix}/alive/7")
            assert eventually(lambda: 7 in feed.alive_now(), 15.0)
            assert 7 not in held()  # ... but not once it is back: it has not said what it holds now

            publisher.put(encode_state(7, 2, 0, np.full(3, 2.0), np.zeros(3), time.time()))
            assert eventually(lambda: 7 in held(), 15.0)
            np.testing.assert_array_equal(held()[7], np.full(3, 2.0))
            events = [(kind, a) for _, kind, a in feed.event_log()]
            token.undeclare()
            publisher.undeclare()
            feed.close()
    assert events == [("join", 7), ("leave", 7), ("join", 7)]
