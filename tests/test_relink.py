"""A router link that came back without its routing state is noticed and healed.

The state loss itself is a timing race inside Zenoh (``swarmpose.router.relink``): a link
that closes and opens again within one 100 ms tree computation.  These tests produce the
state it leaves, deterministically, over real Zenoh on loopback: a peer router with a fixed
Zenoh id declares its router token, closes its session and opens it again under the same id
without the token — to the watching router, a known router linked again whose declarations
never came.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
import zenoh

from swarmpose.router.relink import LinkWatch
from swarmpose.runtime import zconfig
from swarmpose.runtime.security import ROUTER_TOKENS
from swarmpose.tools.launch.processes import ProcessGroup, free_port
from tests.runtime_helpers import eventually

PEER_ID = "5eed00000000000000000000000000a1"
SETTLE_S = 0.5


@contextmanager
def peer_router(connect: str | None, listen: str | None, token: bool) -> Iterator[zenoh.Session]:
    """A router session with the fixed id ``PEER_ID``; with ``token``, it declares its router token."""
    conf = zconfig.router_config([listen or f"tcp/127.0.0.1:{free_port()}"], [connect] if connect else None)
    conf.insert_json5("id", f'"{PEER_ID}"')
    with zconfig.open_session(conf, "peer router") as session:
        kept = session.liveliness().declare_token(f"{ROUTER_TOKENS}/{PEER_ID}") if token else None
        yield session
        if kept is not None:
            kept.undeclare()


def linked(session: zenoh.Session) -> bool:
    return any(str(t.zid) == PEER_ID for t in session.info.transports())


@pytest.mark.parametrize("watcher_opens_the_link", [True, False])
def test_a_known_router_linked_again_without_its_token_is_named(watcher_opens_the_link: bool) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    accepting_settle_s = SETTLE_S if watcher_opens_the_link else 3.0
    own_listen = [] if watcher_opens_the_link else [endpoint]
    conf = zconfig.router_config(own_listen or [f"tcp/127.0.0.1:{free_port()}"],
                                 [endpoint] if watcher_opens_the_link else None)
    peer_side = ({"connect": None, "listen": endpoint} if watcher_opens_the_link
                 else {"connect": endpoint, "listen": None})
    with zconfig.open_session(conf, "watching router") as session:
        links = LinkWatch(session, zconfig.configured_endpoints(conf, "connect/endpoints"),
                          connecting_settle_s=SETTLE_S, accepting_settle_s=accepting_settle_s)
        with peer_router(**peer_side, token=True):
            assert eventually(lambda: linked(session), 10)
            time.sleep(2 * SETTLE_S)
            assert links.stale(time.monotonic()) is None  # its token came over the link
        with peer_router(**peer_side, token=False):
            assert eventually(lambda: linked(session), 10)
            opened = time.monotonic()
            assert links.stale(opened) is None  # not yet: the token may still be on its way
            settle_s = SETTLE_S if watcher_opens_the_link else accepting_settle_s
            assert eventually(lambda: links.stale(time.monotonic()) is not None, settle_s + 5)
            stale = links.stale(time.monotonic())
            assert stale is not None and stale.zid == PEER_ID
            assert time.monotonic() - opened >= settle_s * 0.9  # the opener's or the acceptor's wait
        # the link is gone (its close event may follow the transport list by a moment): nothing to heal
        assert eventually(lambda: links.stale(time.monotonic()) is None, 10)


def test_a_router_never_seen_with_a_token_is_not_expected_to_have_one() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    conf = zconfig.router_config([endpoint])
    with zconfig.open_session(conf, "watching router") as session:
        links = LinkWatch(session, [], connecting_settle_s=SETTLE_S, accepting_settle_s=SETTLE_S)
        with peer_router(connect=endpoint, listen=None, token=False):  # a plain Zenoh router
            assert eventually(lambda: linked(session), 10)
            time.sleep(3 * SETTLE_S)
            assert links.stale(time.monotonic()) is None


def test_a_token_lost_on_a_link_that_had_it_is_a_link_going_down_not_a_stale_one() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    conf = zconfig.router_config([endpoint])
    with zconfig.open_session(conf, "watching router") as session:
        links = LinkWatch(session, [], connecting_settle_s=SETTLE_S, accepting_settle_s=SETTLE_S)
        with peer_router(connect=endpoint, listen=None, token=False) as peer:
            assert eventually(lambda: linked(session), 10)
            token = peer.liveliness().declare_token(f"{ROUTER_TOKENS}/{PEER_ID}")
            time.sleep(2 * SETTLE_S)
            # what a dying link shows first: the token withdrawn over the other routers' paths, while this
            # link's lease has not expired yet
            token.undeclare()
            time.sleep(3 * SETTLE_S)
            assert links.stale(time.monotonic()) is None


@pytest.mark.processes
def test_the_router_process_opens_a_new_session_and_its_peer_links_to_it(tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with ProcessGroup(str(tmp_path / "logs")) as group:
        router = group.start("router", ["router", "--listen", endpoint, "--relink-settle-s", str(SETTLE_S)])
        group.wait_for_line(router, "listening on", 15)
        first_zid = router.log.read_text().split("swarmpose router ", 1)[1].split()[0]
        with peer_router(connect=endpoint, listen=None, token=True) as peer:
            assert eventually(lambda: any(str(t.zid) == first_zid for t in peer.info.transports()), 10)
            time.sleep(1.0)  # the router has seen the token
        with peer_router(connect=endpoint, listen=None, token=False) as peer:
            # it accepted the link: it waits 3 × the settle time, then one pause, then reopens
            group.wait_for_line(router, "without its declarations", 15)
            assert eventually(lambda: router.log.read_text().count("listening on") == 2, 15), router.tail(5)
            second_zid = router.log.read_text().rsplit("swarmpose router ", 1)[1].split()[0]
            assert second_zid != first_zid
            # the peer's own connect retry links it to the new session
            assert eventually(lambda: any(str(t.zid) == second_zid for t in peer.info.transports()), 15)
        assert not group.crashed(), router.tail(10)
