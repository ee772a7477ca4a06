"""Centralized pose-graph solvers of the Gauss–Newton PGO paper (``gauss-newton-pgo.md``).

Pure maths, no I/O.  Modules:

* :mod:`~swarmpose.geometry.rotation` — the dimension-generic pieces (s(·), [u]×, the retraction Ψ);
* :mod:`~swarmpose.pgo.cost` — the SE-Sync cost f and the full-information objective;
* :mod:`~swarmpose.pgo.linalg` — the sparse Cholesky factorisation every solver uses;
* :mod:`~swarmpose.pgo.laplacian` — weighted reduced-Laplacian systems (eq. (13), (21), (22));
* :mod:`~swarmpose.pgo.chordal` — chordal initialisation (Martinec–Pajdla) and positions (13);
* :mod:`~swarmpose.pgo.rs` — Algorithm 1 (RS);
* :mod:`~swarmpose.pgo.linearise` — the PS linearisation (52)–(56)/(62), reusable on a pose subset;
* :mod:`~swarmpose.pgo.ps` — Algorithm 2 (PS);
* :mod:`~swarmpose.pgo.pipeline` — init → RS → PS with timings;
* :mod:`~swarmpose.pgo.robust` — graduated non-convexity (TLS, Geman–McClure) around RS+PS;
* :mod:`~swarmpose.pgo.structure` — the structural parameter ā, (46), (47), (50);
* :mod:`~swarmpose.pgo.noise` — η-scaling (58)/(59) and isotropic noise (Appendix I).

Conventions: measurement k is ``i_k → j_k`` with ``R̃_k = R_iᵀR_j`` and ``t̃_k = R_iᵀ(t_j − t_i)``
(g2o); the paper's ``Z_i^j`` is ``R̃_kᵀ``, its ``λ_k`` is ``τ_k`` and its ``ω_k`` is ``κ_k``.
Rotations are updated on the left, ``R_i ← Ψ(δ_i)·R_i`` (eq. (14)), so δ lives in the global frame.
"""
