"""A call with a wall-time limit: run in a forked child, stopped when it is late.

A call into a C++ library (GTSAM's ``GncLMOptimizer.optimize``) cannot be interrupted from Python,
so :func:`call_within` forks: the child runs the call and sends its result back through a pipe; the
parent waits at most ``limit`` seconds, then kills the child (SIGKILL, by its pid) and reaps it.
The CPU seconds are the child's own: measured around the call (``time.process_time``, every thread)
when it finishes, its resource usage when it was stopped.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Outcome:
    """What the call gave (None if it did not finish), its wall and CPU seconds, finished or not."""

    value: Any
    seconds: float
    cpu_s: float
    finished: bool


def _child(fn: Callable[[], Any], conn: Any) -> None:
    """In the forked child: ``fn()`` timed, then (value, wall s, CPU s) sent; never returns."""
    code = 0
    try:
        start, cpu = time.perf_counter(), time.process_time()
        value = fn()
        conn.send((value, time.perf_counter() - start, time.process_time() - cpu))
    except BaseException:  # the parent sees the pipe close without a result
        code = 1
    finally:
        os._exit(code)


def call_within(fn: Callable[[], Any], limit: float) -> Outcome:
    """``fn()`` in a forked child, given at most ``limit`` wall seconds; its result must pickle.
    A child that fails or dies without a result raises RuntimeError."""
    receive, send = multiprocessing.Pipe(duplex=False)
    start = time.perf_counter()
    pid = os.fork()
    if pid == 0:
        receive.close()
        _child(fn, send)
    send.close()
    ready, result = False, None
    try:
        ready = receive.poll(limit)
        result = receive.recv() if ready else None
    except EOFError:
        pass  # the child exited without a result
    finally:
        receive.close()
        if not ready:
            os.kill(pid, signal.SIGKILL)
        _, _, usage = os.wait4(pid, 0)
    if result is not None:
        value, seconds, cpu = result
        return Outcome(value, seconds, cpu, True)
    if ready:
        raise RuntimeError("the timed call failed in its child process")
    return Outcome(None, time.perf_counter() - start, usage.ru_utime + usage.ru_stime, False)
