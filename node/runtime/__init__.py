"""The agent process: one session, the start-up round and the asynchronous loop around an estimator.

* :mod:`.agent` — the loop (:class:`~.agent.Agent`) and its :class:`~.agent.RuntimeOptions`;
* :mod:`.estimator` — the interface an estimator family implements;
* :mod:`.settings` — an agent's typed settings and :func:`~.settings.make_agent`; :mod:`.flags` declares their flags;
* :mod:`.neighbours` — the latest accepted state of each neighbour, replays and rejections counted;
* :mod:`.wire` — the message envelope and validation pieces every family's messages use;
* :mod:`.faults`, :mod:`.telemetry` — injected loss/delay/pauses, per-iteration CSV;
* :mod:`.zconfig`, :mod:`.security`, :mod:`.lifecycle` — Zenoh configurations, TLS/auth/ACL, signals;
* :mod:`.main` — the ``agent`` command (``python -m swarmpose.runtime.main``).
"""
