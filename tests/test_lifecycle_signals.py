"""SIGTERM always stops a process whose main thread waits on its stop event
(:func:`swarmpose.runtime.lifecycle.stop_on_signals`), however the signal falls.

A child that does nothing but ``stop.wait(0)`` spends most of its time holding the event's lock:
with a handler that called ``stop.set()`` itself, 13 of 20 such children deadlocked on SIGTERM."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

from tests.runtime_helpers import REPO

CHILD = """
import threading
from swarmpose.runtime.lifecycle import stop_on_signals
stop = threading.Event()
stop_on_signals(stop)
print("ready", flush=True)
while not stop.wait(0.0):
    pass
"""
RUNS = 30
EXIT_BOUND_S = 5.0


def test_sigterm_during_event_wait_always_stops_the_waiter():
    exits = []
    for run in range(RUNS):
        child = subprocess.Popen([sys.executable, "-c", CHILD], cwd=REPO, stdout=subprocess.PIPE, text=True)
        try:
            assert child.stdout is not None and child.stdout.readline() == "ready\n"
            time.sleep(0.002 * (run % 7))
            sent = time.monotonic()
            child.send_signal(signal.SIGTERM)
            assert child.wait(EXIT_BOUND_S) == 0
            exits.append(time.monotonic() - sent)
        finally:
            if child.poll() is None:
                child.kill()
                child.wait()
    assert max(exits) < EXIT_BOUND_S
