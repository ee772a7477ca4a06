"""A pre-imported launcher of agent processes: import the agent code once, fork one child per agent.

``python -m swarmpose.runtime.zygote`` is started by :class:`swarmpose.tools.launch.processes.ProcessGroup`
(fork + exec, like any child).  It imports what an agent runs, then reads one JSON request a
line on stdin — ``{"args": [agent flags], "log": path}`` — and answers on stdout with one JSON
line each: ``{"ready": true, "tasks": T}`` once, ``{"pid": P}`` per forked agent (``{"error": why}`` if it
refused), ``{"exit": P, "code": C}`` when an agent ends (C as ``Popen.returncode``: negative for a signal).  A forked
child writes its output to ``log`` (appended, as an exec'd agent does), takes the command line
an exec'd agent would have (``setproctitle``: ``ps`` and cleanups by namespace see the same) and
runs ``swarmpose.runtime.main`` with ``args``; it never returns into the zygote's loop.

Why fork is safe here: the zygote never opens a Zenoh session (nothing here imports more than
the module) and runs one thread — it refuses to fork otherwise (``tasks`` in ``/proc/self/task``
must be 1; OpenBLAS's worker threads are off, ``OPENBLAS_NUM_THREADS=1``, which an agent's 3×3
algebra does not miss).  Every child opens its own session after the fork.  The zygote exits
when its stdin closes (the launcher is gone) or on SIGTERM/SIGINT; its children watch it with
``--watch-parent`` as exec'd agents watch the launcher.
"""

from __future__ import annotations

import gc
import json
import os
import random
import selectors
import signal
import sys
import traceback
from typing import Any

import numpy.ma  # noqa: F401  (numpy imports these on first use, np.unique and the faults' generator:
import numpy.random  # noqa: F401  once here, not once in every child)
import setproctitle

import swarmpose.consensus.estimator  # noqa: F401  (the agent's estimator family, imported before the forks)
from swarmpose.runtime import main as agent_main


def task_count() -> int:
    """Threads of this process (``/proc/self/task``)."""
    return len(os.listdir("/proc/self/task"))


def _report(message: dict[str, Any]) -> None:
    sys.stdout.write(json.dumps(message) + "\n")
    sys.stdout.flush()


def _run_child(args: list[str], log: str, gate: tuple[int, int]) -> None:
    """In the forked child: wait at the gate, signals back to their defaults, stdio to the log, run the
    agent, exit."""
    os.close(gate[1])
    os.read(gate[0], 1)  # EOF once the zygote has forked the whole batch
    signal.set_wakeup_fd(-1)
    for sig in (signal.SIGCHLD, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    # the command line an exec'd agent has, so that ps, pgrep and cleanups by namespace see the same
    setproctitle.setproctitle(" ".join([sys.executable, "-m", "swarmpose.runtime.main", *args]))
    random.seed()
    code = 1
    try:
        os.closerange(3, os.sysconf("SC_OPEN_MAX"))  # the zygote's pipes and selector are not the agent's
        out = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.dup2(out, 1)
        os.dup2(out, 2)
        os.close(out)
        os.close(null)
        code = agent_main.main(args)
    except SystemExit as exc:  # argparse's usage errors
        code = exc.code if isinstance(exc.code, int) else 1
    except BaseException:
        traceback.print_exc()
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


def _fork(request: dict[str, Any], gate: tuple[int, int]) -> int:
    tasks = task_count()
    if tasks != 1:
        raise RuntimeError(f"zygote: {tasks} threads; forking is safe only with one")
    pid = os.fork()
    if pid == 0:
        _run_child([str(a) for a in request["args"]], str(request["log"]), gate)
    return pid


def _reap() -> None:
    while True:
        try:
            pid, status = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            return
        _report({"exit": pid, "code": os.waitstatus_to_exitcode(status)})


def serve() -> int:
    """The request loop: fork on each stdin line, report exits, end at EOF."""
    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_w, False)
    signal.set_wakeup_fd(wake_w)
    signal.signal(signal.SIGCHLD, lambda *_: None)  # a handler, so that the wake-up fd is written
    selector = selectors.DefaultSelector()
    selector.register(0, selectors.EVENT_READ)
    selector.register(wake_r, selectors.EVENT_READ)
    gc.freeze()  # the imported code is shared copy-on-write by every child: keep the collector off it
    _report({"ready": True, "tasks": task_count(), "pid": os.getpid()})
    pending = b""  # stdin is read raw: a burst of requests must not wait in a buffer select() cannot see
    while True:
        for key, _ in selector.select():
            if key.fileobj == wake_r:
                os.read(wake_r, 512)
                _reap()
                continue
            chunk = os.read(0, 1 << 16)
            if not chunk:
                return 0
            pending += chunk
            lines = pending.split(b"\n")
            pending = lines.pop()
            _fork_batch([json.loads(line) for line in lines])


def _fork_batch(requests: list[dict[str, Any]]) -> None:
    """Fork every request of a batch, then let the children go together: a child that started at once
    would compete for the CPU with the zygote's remaining forks (a batch of 50 took seconds).  The
    scenario files the batch names are parsed first, once, for all of its agents."""
    for path in {str(r["args"][k + 1]) for r in requests for k, a in enumerate(r["args"][:-1]) if a == "--scenario"}:
        agent_main.preload_scenario(path)
    gate = os.pipe()
    for request in requests:
        try:
            _report({"pid": _fork(request, gate)})
        except RuntimeError as exc:
            _report({"error": str(exc)})
    os.close(gate[1])
    os.close(gate[0])


def main() -> int:
    try:
        return serve()
    except KeyboardInterrupt:
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
