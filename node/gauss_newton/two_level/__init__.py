"""The two-level method: the centralized pipeline run by the agents in lock-step.

* :mod:`.pcg` — two-level preconditioned conjugate gradients on the team's normal equations;
* :mod:`.stages` — bulk-synchronous stages over neighbour messages (exchange, gather);
* :mod:`.agent` — chordal → positions → PS as one stage program;
* :mod:`.estimator`, :mod:`.messages` — the runtime adapter and its stage messages.
"""
