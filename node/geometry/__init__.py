"""Rotations and rigid poses: :mod:`.so3`, :mod:`.so2`, :mod:`.pose`, and :mod:`.rotation`, the one place
where the 2-D and 3-D code paths part (log/exp, projection, the δ = a·sinθ pieces of the solvers)."""
