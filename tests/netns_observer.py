"""A streaming observer for the multi-machine test: ``python -m tests.netns_observer [observe flags]``.

It runs swarmpose's own :class:`swarmpose.tools.observe.observer.Observer` (the one behind ``swarmpose
observe``) with the same connection and security flags, but never stops on a verdict:
every ``--period`` seconds it prints one JSON line ``{"t", "alive", "events", "distance"}``
so a test can follow a team through a network partition and back.  It exits on SIGTERM
or after ``--timeout`` seconds.
"""

from __future__ import annotations

import argparse
import json
import threading
import time

from swarmpose.consensus.judge import ConsensusJudge
from swarmpose.runtime import zconfig
from swarmpose.runtime.lifecycle import stop_on_signals
from swarmpose.runtime.security import add_security_options, security_from_args
from swarmpose.tools.observe.feed import TeamFeed
from swarmpose.tools.observe.observer import ObserveOptions, Observer


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--config", required=True)
    p.add_argument("--namespace", required=True)
    p.add_argument("--expect", type=int, required=True)
    p.add_argument("--period", type=float, default=0.25)
    p.add_argument("--timeout", type=float, default=120.0)
    add_security_options(p)
    args = p.parse_args()
    stop = threading.Event()
    stop_on_signals(stop)
    conf = zconfig.client_config([], args.config, security=security_from_args(args))
    with zconfig.open_session(conf, "netns observer") as session:
        feed = TeamFeed(session, args.namespace)
        options = ObserveOptions(namespace=args.namespace, timeout_s=args.timeout, expected_agents=args.expect)
        observer = Observer(feed, options, lambda meas: ConsensusJudge(meas))
        deadline = time.monotonic() + args.timeout
        while not stop.is_set() and time.monotonic() < deadline:
            observer.poll()
            line = {"t": observer.elapsed(), "alive": sorted(feed.alive_now()),
                    "events": [[t, kind, a] for t, kind, a in feed.event_log()], "distance": observer.distance}
            print(json.dumps(line), flush=True)
            stop.wait(args.period)
        feed.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
