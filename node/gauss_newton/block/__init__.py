"""The block method: barrier-free block updates of each agent's poses.

* :mod:`.chordal` — distributed chordal initialisation (block sweeps of the chordal systems);
* :mod:`.step` — one agent's block Gauss–Newton step, never raising its local objective;
* :mod:`.agent` — phases, settling and switching of one agent;
* :mod:`.estimator` — the runtime adapter.
"""
