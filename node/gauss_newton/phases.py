"""The phases a gauss-newton agent goes through, in order, and the phase of a finished program.

Both methods name their phases alike, so the observer and the ``estimate`` messages read them
the same way: the chordal ``rotation`` relaxation, the ``translation`` positions (13), then
``gauss-newton`` steps; the two-level method ends in :data:`FINISHED`.
"""

ROTATION, TRANSLATION, GAUSS_NEWTON = "rotation", "translation", "gauss-newton"
PHASES = (ROTATION, TRANSLATION, GAUSS_NEWTON)
# A two-level agent whose program ran to its end (the block method never finishes: it keeps stepping).
FINISHED = "done"
