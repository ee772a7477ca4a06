"""Process lifecycle shared by the agent and router processes: signals and parent watching."""

from __future__ import annotations

import os
import signal
import threading

# After the parent is gone, how long a clean shutdown may take before the process exits hard.
HARD_EXIT_AFTER_S = 2.0
POLL_S = 0.2


def stop_on_signals(stop: threading.Event) -> None:
    """SIGINT/SIGTERM set ``stop``; the main loop then closes its Zenoh session and returns.

    The handler does not call ``stop.set()`` itself: Python runs a signal handler in the main
    thread between two bytecodes, and if that thread is inside ``stop.wait()`` at that moment
    — where the agent's, router's and streaming observer's main threads spend their time —
    it may hold the event's internal (non-reentrant) lock, so ``set()`` would wait for the
    lock its own thread holds, forever (py-spy showed ``Event.set`` under ``Condition.wait``
    in a hung observer; cpython issue 126434 is the same trap with multiprocessing's Event).
    A short-lived thread sets the event instead, once the main thread has let the lock go.
    """
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: _set_from_another_thread(stop))


def _set_from_another_thread(event: threading.Event) -> None:
    threading.Thread(target=event.set, name="stop-on-signal", daemon=True).start()


def watch_parent(parent_pid: int, stop: threading.Event) -> None:
    """Set ``stop`` once ``parent_pid`` is no longer our parent; exit hard if shutdown then stalls.

    The parent passes its own pid, so a parent that dies before this thread starts is
    still noticed.  A child blocked inside Zenoh (say, connecting to a router that died
    with the parent) cannot observe ``stop``: it is ended with ``os._exit`` after
    ``HARD_EXIT_AFTER_S`` so that no orphan is ever left running.
    """

    def watch() -> None:
        while os.getppid() == parent_pid:
            if stop.wait(POLL_S):
                return
        stop.set()
        threading.Event().wait(HARD_EXIT_AFTER_S)
        os._exit(1)

    threading.Thread(target=watch, name="watch-parent", daemon=True).start()
