"""``swarmpose router``: a Zenoh router process for a swarmpose team.

The eclipse-zenoh wheel ships no ``zenohd``; a Python session opened in ``router`` mode
with listen endpoints is a complete router.  It prints its endpoints, then waits for
SIGINT/SIGTERM and closes the session cleanly.  A link to another router that comes back
without its routing state (:mod:`swarmpose.router.relink`) makes it close its session and,
after ``RELINK_PAUSE_S``, open a new one.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time

import zenoh

from swarmpose.router.relink import CONNECTING_SETTLE_S, LinkWatch, StaleLink
from swarmpose.runtime import zconfig
from swarmpose.runtime.arguments import Parser, positive_int
from swarmpose.runtime.heap import HeapTrimmer
from swarmpose.runtime.lifecycle import stop_on_signals, watch_parent
from swarmpose.runtime.security import add_security_options, security_from_args

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"
# How long a router that lost a link's state stays away: longer than a tree computation (100 ms) and the
# link-state exchange that follows, so its peers' trees lose it before its new session appears.
RELINK_PAUSE_S = 1.0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("router", help="run a Zenoh router")
    p.add_argument("--listen", action="append", default=None, metavar="ENDPOINT",
                   help=f"endpoint to listen on (repeatable; default {DEFAULT_LISTEN})")
    p.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                   help="another router to link to (repeatable), for multi-site deployments")
    p.add_argument("--config", default=None, metavar="FILE.json5", help="Zenoh configuration applied first")
    p.add_argument("--lease-ms", type=positive_int, default=zconfig.DEFAULT_LEASE_MS, metavar="MS",
                   help="link lease (liveliness), ms")
    add_security_options(p, router=True)
    p.add_argument("--watch-parent", type=int, default=None, metavar="PID", help=argparse.SUPPRESS)
    # Tests only: how long a link to a known router may lack its token (the acceptor waits 3×).
    p.add_argument("--relink-settle-s", type=float, default=CONNECTING_SETTLE_S, help=argparse.SUPPRESS)
    p.set_defaults(func=run)


def serve(stop: threading.Event, links: LinkWatch) -> StaleLink | None:
    """Wait until ``stop`` is set (None) or a router link has lost its routing state (that link)."""
    heap = HeapTrimmer()
    while not stop.wait(0.2):
        now = time.monotonic()
        heap.maybe_trim(now)
        stale = links.stale(now)
        if stale is not None:
            return stale
    return None


def run(args: argparse.Namespace) -> int:
    # Zenoh's own log (links opened and closed, routing), on stdout, only when RUST_LOG names what to show
    # (e.g. RUST_LOG=zenoh=info): without it a failure stays swarmpose's one line.
    zenoh.try_init_log_from_env()
    listen = args.listen or ([] if args.config else [DEFAULT_LISTEN])
    security = security_from_args(args)
    stop = threading.Event()
    stop_on_signals(stop)
    if args.watch_parent is not None:
        watch_parent(args.watch_parent, stop)
    while True:
        conf = zconfig.router_config(listen, args.connect, args.config, args.lease_ms, security=security)
        with zconfig.open_session(conf, "router") as session:
            shown = ", ".join(listen) if listen else "(from config)"
            print(f"swarmpose router {session.zid()} listening on {shown}", flush=True)
            links = LinkWatch(session, zconfig.configured_endpoints(conf, "connect/endpoints"),
                              connecting_settle_s=args.relink_settle_s, accepting_settle_s=3 * args.relink_settle_s)
            stale = serve(stop, links)
        if stale is None:
            break
        print(f"swarmpose router: the link to router {stale.zid} has been up {stale.open_s:.1f} s without its "
              f"declarations; opening a new session in {RELINK_PAUSE_S:g} s", flush=True)
        if stop.wait(RELINK_PAUSE_S):
            break
    print("swarmpose router stopped", flush=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m swarmpose.router.main ...``: the router alone, without importing the operator tools."""
    from swarmpose.errors import SwarmposeError

    parser = Parser(prog="swarmpose")
    sub = parser.add_subparsers(dest="command", required=True)
    register(sub)
    args = parser.parse_args(["router", *(sys.argv[1:] if argv is None else argv)])
    try:
        return int(args.func(args) or 0)
    except SwarmposeError as exc:
        print(f"swarmpose router: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
