"""The launcher side of :mod:`swarmpose.runtime.zygote`: start it, ask it to fork agents, track them.

:class:`Zygote` runs the pre-imported launcher as an ordinary child (fork + exec) and talks to it
over its stdin/stdout; :class:`ForkedChild` is a forked agent with the part of
``subprocess.Popen``'s interface that :class:`~swarmpose.tools.launch.processes.ProcessGroup` and its
users need (``pid``, ``returncode``, ``poll``, ``wait``, ``send_signal``, ``terminate``, ``kill``).
Signals go through a pidfd opened as soon as the pid is known, so a signal can never reach a
recycled pid; exit codes come from the zygote, which reaps its children.
"""

from __future__ import annotations

import json
import os
import queue
import select
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from swarmpose.errors import SwarmposeError

READY_TIMEOUT_S = 60.0
FORK_TIMEOUT_S = 10.0
# How often a wait for a forked agent looks again when its exit report has not come.
POLL_S = 0.05
# The exit status of a forked agent whose zygote ended before reporting it.
UNKNOWN_EXIT = -1


class ForkedChild:
    """An agent process forked by the zygote (not a child of this process)."""

    def __init__(self, pid: int, zygote: Zygote) -> None:
        self.pid = pid
        self.returncode: int | None = None
        self._zygote = zygote
        self._done = threading.Event()
        self._fd_lock = threading.Lock()  # the pidfd is closed once the exit is known, never while in use
        try:
            self._pidfd: int | None = os.pidfd_open(pid)
        except ProcessLookupError:  # already gone and reaped: its exit report is on its way
            self._pidfd = None

    def _exited(self, code: int) -> None:
        with self._fd_lock:
            self.returncode = code
            self._done.set()
            if self._pidfd is not None:
                os.close(self._pidfd)
                self._pidfd = None

    def _dead_without_report(self) -> bool:
        """The zygote is gone (no report will come) and the process has ended."""
        if self._zygote.alive():
            return False
        with self._fd_lock:
            if self._pidfd is None:
                return True
            readable, _, _ = select.select([self._pidfd], [], [], 0)
            return bool(readable)

    def poll(self) -> int | None:
        if not self._done.is_set() and self._dead_without_report():
            self._exited(UNKNOWN_EXIT)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        """Wait for the exit (as ``Popen.wait``); ``timeout`` is wall time, however late the polls run."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if timeout is not None and deadline is not None and time.monotonic() >= deadline:
                raise subprocess.TimeoutExpired(f"pid {self.pid}", timeout)
            self._done.wait(POLL_S)
        assert self.returncode is not None
        return self.returncode

    def send_signal(self, sig: int) -> None:
        with self._fd_lock:
            if self._pidfd is None or self._done.is_set():
                return
            try:
                signal.pidfd_send_signal(self._pidfd, sig)
            except ProcessLookupError:
                pass

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


class Zygote:
    """The pre-imported launcher process and the agents it forked."""

    def __init__(self, log: Path) -> None:
        env = {**os.environ, "PYTHONUNBUFFERED": "1", "OPENBLAS_NUM_THREADS": "1"}
        with open(log, "ab") as err:
            self.popen = subprocess.Popen([sys.executable, "-m", "swarmpose.runtime.zygote"], stdin=subprocess.PIPE,
                                          stdout=subprocess.PIPE, stderr=err, env=env)
        assert self.popen.stdin is not None and self.popen.stdout is not None
        self._stdin, self._stdout = self.popen.stdin, self.popen.stdout
        self._lock = threading.Lock()  # one fork request at a time
        self._table_lock = threading.Lock()  # the children and early exits (the reader takes only this one)
        self._forks: queue.Queue[dict[str, Any]] = queue.Queue()
        self._children: dict[int, ForkedChild] = {}
        self._early_exits: dict[int, int] = {}
        self._ready: queue.Queue[dict[str, Any]] = queue.Queue()
        self._reader = threading.Thread(target=self._read, name="zygote-reader", daemon=True)
        self._reader.start()
        self._log = log
        self.pid = self.popen.pid
        self.tasks: int | None = None  # its thread count when it was ready to fork (1)

    def _wait_ready(self) -> None:
        """Wait for its imports (started early, they overlap the launcher's other work)."""
        if self.tasks is not None:
            return
        try:
            ready = self._ready.get(timeout=READY_TIMEOUT_S)
        except queue.Empty:
            self.stop()
            raise SwarmposeError(f"the agent zygote did not start within {READY_TIMEOUT_S:g} s "
                                 f"(see {self._log})") from None
        self.tasks = int(ready["tasks"])

    def _read(self) -> None:
        for line in self._stdout:
            msg = json.loads(line)
            if "ready" in msg:
                self._ready.put(msg)
            elif "pid" in msg or "error" in msg:
                self._forks.put(msg)
            elif "exit" in msg:
                with self._table_lock:  # a restarted agent is a new child: the table keeps the live ones only
                    child = self._children.pop(int(msg["exit"]), None)
                    if child is None:
                        self._early_exits[int(msg["exit"])] = int(msg["code"])
                if child is not None:
                    child._exited(int(msg["code"]))

    def alive(self) -> bool:
        return self.popen.poll() is None

    def fork(self, args: list[str], log: Path) -> ForkedChild:
        """Fork one agent running ``swarmpose agent ARGS`` with its output appended to ``log``."""
        (child,) = self.fork_many([(args, log)])
        return child

    def fork_many(self, requests: list[tuple[list[str], Path]]) -> list[ForkedChild]:
        """Fork one agent per ``(args, log)``; every request is sent before the first answer is read,
        so the zygote forks them back to back instead of waiting on this process between forks."""
        with self._lock:
            self._wait_ready()
            if not self.alive():
                raise SwarmposeError(f"the agent zygote exited with code {self.popen.returncode}")
            self._stdin.write(b"".join((json.dumps({"args": args, "log": str(log)}) + "\n").encode()
                                       for args, log in requests))
            self._stdin.flush()
            return [self._answer() for _ in requests]

    def _answer(self) -> ForkedChild:
        """The next fork answer, as a tracked child (its exit may already have been reported)."""
        try:
            answer = self._forks.get(timeout=FORK_TIMEOUT_S)
        except queue.Empty:
            raise SwarmposeError(f"the agent zygote did not fork within {FORK_TIMEOUT_S:g} s") from None
        if "error" in answer:
            raise SwarmposeError(str(answer["error"]))
        pid = int(answer["pid"])
        child = ForkedChild(pid, self)
        with self._table_lock:
            code = self._early_exits.pop(pid, None)
            if code is None:
                self._children[pid] = child
        if code is not None:
            child._exited(code)
        return child

    def stop(self) -> None:
        """Close its stdin (it exits at EOF); SIGKILL if it has not after a moment."""
        try:
            self._stdin.close()
        except OSError:
            pass
        try:
            self.popen.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            self.popen.wait()
