"""A hostile process for the security tests: ``python -m tests.rogue_client SPEC.json``.

SPEC names the router endpoint, the namespace, the agent ids to impersonate, a duration,
and a list of attempts, each a set of client credentials (``tls_ca``, ``tls_cert``,
``tls_key``, ``user``, ``password``; any may be missing, ``endpoint`` may override the
router's).  For ``duration_s`` it keeps trying every attempt; whenever one gets a session
it publishes well-formed fake states for every impersonated id, declares a fake ``meas``
queryable and a liveliness token for an extra id.  On exit it prints one JSON line:
``{"refused": {attempt: count}, "connected": {attempt: count}, "published": n}``.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from swarmpose.consensus import messages
from swarmpose.errors import SwarmposeError
from swarmpose.runtime import zconfig
from swarmpose.runtime.security import Security

if TYPE_CHECKING:
    import zenoh

CONNECT_TIMEOUT_MS = 500


def _replier(key: str, payload: bytes) -> Callable[[zenoh.Query], None]:
    """A queryable callback answering every query with ``payload`` under ``key``."""

    def reply(query: zenoh.Query) -> None:
        query.reply(key, payload)

    return reply


def main(spec_path: str) -> int:
    spec = json.loads(open(spec_path).read())
    prefix = zconfig.namespace_prefix(spec["namespace"])
    refused = {a["name"]: 0 for a in spec["attempts"]}
    connected = dict(refused)
    published = 0
    deadline = time.monotonic() + spec["duration_s"]
    fake_t, fake_x = np.full(3, 5.0), np.array([0.5, -0.5, 0.25])
    while time.monotonic() < deadline:
        for attempt in spec["attempts"]:
            creds = {k: attempt.get(k) for k in ("tls_ca", "tls_cert", "tls_key", "user", "password")}
            conf = zconfig.client_config([attempt.get("endpoint", spec["endpoint"])],
                                         connect_timeout_ms=CONNECT_TIMEOUT_MS,
                                         security=Security(mtls=False, **creds))
            try:
                session = zconfig.open_session(conf, "rogue")
            except SwarmposeError:
                refused[attempt["name"]] += 1
                continue
            connected[attempt["name"]] += 1
            with session:
                extra = spec["extra_id"]
                token = session.liveliness().declare_token(f"{prefix}/alive/{extra}")
                fake_meas = messages.encode_measurements(extra, 3, np.array([spec["ids"][0]]), np.zeros((1, 3)),
                                                     np.eye(3)[None], estimator="consensus", mode="pose", law="21",
                                                     consistency="pairwise", known_R=None)
                queryable = session.declare_queryable(f"{prefix}/agent/{extra}/meas",
                                                      _replier(f"{prefix}/agent/{extra}/meas", fake_meas))
                until = min(deadline, time.monotonic() + 1.0)
                k = 10**6
                while time.monotonic() < until:
                    for agent in spec["ids"]:
                        session.put(f"{prefix}/agent/{agent}/state",
                                    messages.encode_state(agent, 1, k, fake_t, fake_x, time.time() + 3600))
                        published += 1
                    k += 1
                    time.sleep(0.01)
                queryable.undeclare()
                token.undeclare()
    print(json.dumps({"refused": refused, "connected": connected, "published": published}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1]))
