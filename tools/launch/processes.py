"""Child processes of ``spawn``: a router and agents, started and always stopped.

Children are started with ``subprocess`` (fork + immediate exec, never a bare fork of a
process that has Zenoh threads) and ``--watch-parent``, so even if the parent is killed
with SIGKILL they notice within a fraction of a second and exit.  With ``zygote=True``
agents are instead forked by a pre-imported launcher (:mod:`swarmpose.runtime.zygote`, itself
started by fork + exec and single-threaded, without any Zenoh session, when it forks), so a
team pays for the interpreter and the imports once rather than once per agent; each agent
watches the zygote, which ends when this process does.  :class:`ProcessGroup` stops every
child it started — SIGTERM, then SIGKILL after a grace period, by pid (a pidfd for forked
agents) — on normal exit, on an exception, and on SIGINT/SIGTERM of the parent.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any, Self

from swarmpose.errors import SwarmposeError
from swarmpose.tools.launch.zygote import ForkedChild, Zygote

GRACE_S = 2.0

# What signal.signal takes and returns.
_Handler = Callable[[int, FrameType | None], Any] | int | signal.Handlers | None


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free on ``host`` a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


# Entry points that import only what each process needs (an agent never imports the tools).
ENTRY_POINTS = {"agent": "swarmpose.runtime.main", "router": "swarmpose.router.main"}


def cli_command(*args: str) -> list[str]:
    """The command line running ``swarmpose ARGS`` with this interpreter."""
    module = ENTRY_POINTS.get(args[0]) if args else None
    if module is not None:
        return [sys.executable, "-m", module, *args[1:]]
    return [sys.executable, "-m", "swarmpose.tools.cli", *args]


@dataclass
class Child:
    """A started child process and where its output goes."""

    name: str
    args: list[str]
    popen: subprocess.Popen | ForkedChild
    log: Path
    expected_exit: bool = False

    def tail(self, lines: int = 5) -> str:
        try:
            return "\n".join(self.log.read_text(errors="replace").strip().splitlines()[-lines:])
        except OSError:
            return ""


class ProcessGroup:
    """Every child process of one ``spawn``; a context manager that stops them all."""

    def __init__(self, log_dir: str | None = None, zygote: bool = False) -> None:
        self.log_dir = Path(log_dir or tempfile.mkdtemp(prefix="swarmpose-"))
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.children: dict[str, Child] = {}
        self.use_zygote = zygote
        self.zygote: Zygote | None = None  # started with the first agent
        self._previous_handlers: dict[int, _Handler] = {}

    def __enter__(self) -> Self:
        for sig in (signal.SIGTERM, signal.SIGHUP):
            self._previous_handlers[sig] = signal.signal(sig, self._raise_interrupt)
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop_all()
        for sig, handler in self._previous_handlers.items():
            signal.signal(sig, handler)

    @staticmethod
    def _raise_interrupt(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    def start(self, name: str, args: list[str]) -> Child:
        """Start ``swarmpose ARGS --watch-parent`` as child ``name``; output to ``<log_dir>/<name>.log``.

        With ``zygote``, an ``agent`` is forked by the zygote and watches it instead."""
        (child,) = self.start_many([(name, args)])
        return child

    def start_many(self, children: list[tuple[str, list[str]]]) -> list[Child]:
        """:meth:`start` of each ``(name, args)``; the zygote's agents are forked in one batch."""
        forked = [(n, a) for n, a in children if self.use_zygote and a and a[0] == "agent"]
        popens: dict[str, subprocess.Popen | ForkedChild] = {}
        if forked:
            self.prepare_zygote()
            assert self.zygote is not None
            watch = ["--watch-parent", str(self.zygote.pid)]
            batch = self.zygote.fork_many([([*a[1:], *watch], self.log_dir / f"{n}.log") for n, a in forked])
            popens.update(zip((n for n, _ in forked), batch, strict=True))
        started = []
        for name, args in children:
            log = self.log_dir / f"{name}.log"
            popen = popens.get(name)
            if popen is None:
                with open(log, "ab") as out:
                    popen = subprocess.Popen(
                        cli_command(*args, "--watch-parent", str(os.getpid())), stdin=subprocess.DEVNULL,
                        stdout=out, stderr=subprocess.STDOUT, env={**os.environ, "PYTHONUNBUFFERED": "1"},
                    )
            child = Child(name, list(args), popen, log)
            self.children[name] = child
            started.append(child)
        return started

    def prepare_zygote(self) -> None:
        """Start the zygote now (with ``zygote``), so that its imports overlap what the caller does
        before its first agent (``spawn``: waiting for the router)."""
        if self.use_zygote and self.zygote is None:
            self.zygote = Zygote(self.log_dir / "zygote.log")

    def restart(self, name: str) -> Child:
        """Start child ``name`` again with the same arguments (after it was killed)."""
        old = self.children[name]
        if old.popen.poll() is None:
            old.popen.kill()
            old.popen.wait()
        return self.start(name, old.args)

    def wait_for_line(self, child: Child, needle: str, timeout_s: float) -> None:
        """Wait until ``needle`` appears in the child's log, or raise if it exits or times out."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if needle in child.log.read_text(errors="replace"):
                return
            if child.popen.poll() is not None:
                raise SwarmposeError(f"{child.name} exited with code {child.popen.returncode}: {child.tail()}")
            time.sleep(0.02)
        raise SwarmposeError(f"{child.name} did not start within {timeout_s:g} s: {child.tail()}")

    def crashed(self) -> list[Child]:
        """Children that exited although nobody asked them to."""
        return [c for c in self.children.values() if not c.expected_exit and c.popen.poll() is not None]

    def signal(self, name: str, sig: int, expected_exit: bool = True) -> None:
        """Send ``sig`` to child ``name`` (kill -9, SIGSTOP, SIGCONT, ... for fault schedules)."""
        child = self.children[name]
        child.expected_exit = child.expected_exit or expected_exit
        if child.popen.poll() is None:
            child.popen.send_signal(sig)

    def stop_all(self) -> None:
        """SIGCONT + SIGTERM every live child, then SIGKILL what is left after the grace period."""
        live = [c for c in self.children.values() if c.popen.poll() is None]
        for c in live:
            c.expected_exit = True
            try:
                c.popen.send_signal(signal.SIGCONT)
                c.popen.terminate()
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + GRACE_S
        for c in live:
            try:
                c.popen.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                c.popen.kill()
                c.popen.wait()
        if self.zygote is not None:
            self.zygote.stop()
            self.zygote = None
