"""Notice a link to another router that came back without the routing state it must carry.

Routers linked to one another exchange link states and compute a shortest-path tree per
router; declarations (subscribers, queryables, liveliness tokens) travel along those trees,
and a router sends its declarations over a link when the link appears among the children
of a tree.  Zenoh 1.10 recomputes the trees at most every 100 ms, coalescing the changes in
between.  When a link closes and opens again inside one such window — a host's two router
links time out together and the network is back a few tens of milliseconds later — the
tree before and the tree after are the same, so nothing is sent over the new link: the
routers are linked, yet neither knows the other's subscribers and tokens, and the agents
behind them stay apart for as long as the topology does not change again.

Every swarmpose router therefore declares a liveliness token ``swarmpose/@routers/<zid>``
(a verbatim ``@`` chunk: no team's wildcard matches it) and watches the others'.  A token is
one of the declarations a link carries, so a router linked to a router whose token it saw
before, but which has not had it at any moment since the link opened ``settle_s`` ago, has
lost that link's state: :meth:`LinkWatch.stale` names it, and the router reopens its session
(``swarmpose.router.main``).  The reopened router is a new node with a new Zenoh id, which
every tree takes as a change.  The router that opened the link waits ``CONNECTING_SETTLE_S``,
the one that accepted it ``ACCEPTING_SETTLE_S``: when both lost the state, the opener
reopens first and the acceptor, whose link to the old id then closes, has nothing to do.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import zenoh

from swarmpose.runtime.security import ROUTER_TOKENS

# How long after a link to a known router opened its token may still be on its way.  The tokens
# of a healthy link arrive within one tree computation (100 ms); a saturated host takes longer.
CONNECTING_SETTLE_S = 5.0
ACCEPTING_SETTLE_S = 15.0


@dataclass(frozen=True)
class StaleLink:
    """A link to router ``zid`` open for ``open_s`` seconds without that router's token."""

    zid: str
    open_s: float


def _locator(endpoint: str) -> str:
    """``proto/address`` of an endpoint, without its metadata (``?``) and configuration (``#``)."""
    return endpoint.split("#", 1)[0].split("?", 1)[0]


class LinkWatch:
    """The router links of one session and the router tokens that came over them (thread-safe)."""

    def __init__(self, session: zenoh.Session, connect: list[str], connecting_settle_s: float = CONNECTING_SETTLE_S,
                 accepting_settle_s: float = ACCEPTING_SETTLE_S) -> None:
        self._connect = {_locator(e) for e in connect}
        self._settle = {True: connecting_settle_s, False: accepting_settle_s}
        self._lock = threading.Lock()
        self._seen: set[str] = set()        # routers whose token ever arrived
        self._present: set[str] = set()     # routers whose token is declared now
        self._opened: dict[str, float] = {}  # routers linked now → when the link opened
        self._opener: set[str] = set()      # routers linked now through a link this router opened
        # Routers linked now whose token was here at some moment since the link opened.  One that loses
        # it later is a link going down (its other paths went first), not a link that came back empty.
        self._arrived: set[str] = set()
        liveliness = session.liveliness()
        self._entities = [
            liveliness.declare_token(f"{ROUTER_TOKENS}/{session.zid()}"),
            liveliness.declare_subscriber(f"{ROUTER_TOKENS}/*", self._on_token, history=True),
            session.info.declare_transport_events_listener(self._on_transport, history=True),
            session.info.declare_link_events_listener(self._on_link, history=True),
        ]

    def _on_token(self, sample: zenoh.Sample) -> None:
        zid = str(sample.key_expr).rsplit("/", 1)[1]
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._seen.add(zid)
                self._present.add(zid)
                if zid in self._opened:
                    self._arrived.add(zid)
            else:
                self._present.discard(zid)

    def _on_transport(self, event: zenoh.TransportEvent) -> None:
        if event.transport.whatami != zenoh.WhatAmI.ROUTER:
            return
        zid = str(event.transport.zid)
        with self._lock:
            if event.kind == zenoh.SampleKind.PUT:
                self._opened[zid] = time.monotonic()
                if zid in self._present:  # its token came (over this link or another path) before this event
                    self._arrived.add(zid)
                else:
                    self._arrived.discard(zid)
            else:
                self._opened.pop(zid, None)
                self._opener.discard(zid)
                self._arrived.discard(zid)

    def _on_link(self, event: zenoh.LinkEvent) -> None:
        if event.kind == zenoh.SampleKind.PUT and _locator(str(event.link.dst)) in self._connect:
            with self._lock:
                self._opener.add(str(event.link.zid))

    def stale(self, now: float) -> StaleLink | None:
        """A link to a router whose token this session saw before but has not had at any moment in the
        link's settle time since it opened (``now`` on the ``time.monotonic`` clock), or None."""
        with self._lock:
            for zid, opened in self._opened.items():
                open_s = now - opened
                empty = zid in self._seen and zid not in self._arrived
                if empty and open_s > self._settle[zid in self._opener]:
                    return StaleLink(zid, open_s)
        return None
