"""A Python thread state that stays on the Zenoh threads that run the agent's neighbour callbacks.

The neighbours' ``state`` callbacks run on Zenoh's own (Rust) receive threads
(``indirect=False``, :mod:`swarmpose.runtime.agent`).  Such a thread has no Python thread state:
each callback takes the GIL through ``PyGILState_Ensure``, which creates one, and gives it back
through ``PyGILState_Release``, which destroys it again — per message, a cost larger than
decoding the message (docs/consensus.md, "Hot path").  One ``PyGILState_Ensure`` left unmatched
on each such thread keeps its thread state for the life of the process: later callbacks find it
and only take and release the GIL (the documented API; its counter is simply never brought back
to zero on those few threads).
"""

from __future__ import annotations

import ctypes
import threading

_kept: set[int] = set()


def keep_thread_state() -> None:
    """Keep the calling thread's Python thread state (call with the GIL held; once per thread takes effect)."""
    ident = threading.get_ident()
    if ident not in _kept:
        ctypes.pythonapi.PyGILState_Ensure()
        _kept.add(ident)
