"""Helpers for the multi-process tests: run swarmpose commands, find leftover processes, wait for a
condition; and :func:`accepted`, a decoded message that must not be a rejection."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numpy as np

from swarmpose.runtime.wire import Rejected

REPO = Path(__file__).resolve().parents[1]
T = TypeVar("T")


def accepted(decoded: T | Rejected) -> T:
    """A decoder's result that the test expects to be accepted (asserts it is no :class:`Rejected`)."""
    assert not isinstance(decoded, Rejected), decoded
    return decoded


def unique_namespace(prefix: str = "t") -> str:
    return f"{prefix}{uuid.uuid4().hex[:10]}"


def swarmpose(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    """Run ``swarmpose ARGS`` with this interpreter; the child is killed on timeout."""
    return subprocess.run([sys.executable, "-m", "swarmpose.tools.cli", *args], cwd=REPO, capture_output=True,
                          text=True, timeout=timeout)


def processes_matching(needle: str) -> list[str]:
    """Command lines of live processes containing ``needle`` (zombies excluded)."""
    out = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            if (proc / "stat").read_text().split(") ", 1)[1].startswith("Z"):
                continue
            cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if needle in cmd and " -m pytest" not in cmd and int(proc.name) != os.getpid():
            out.append(f"{proc.name}: {cmd}")
    return out


def eventually(predicate: Callable[[], bool], timeout_s: float) -> bool:
    """Whether ``predicate`` holds within ``timeout_s`` (looked at every 20 ms)."""
    deadline = time.monotonic() + timeout_s
    while not predicate() and time.monotonic() < deadline:
        time.sleep(0.02)
    return predicate()


def wait_until_gone(needle: str, timeout: float) -> list[str]:
    """Wait up to ``timeout`` for every process matching ``needle`` to exit; returns the survivors."""
    deadline = time.monotonic() + timeout
    left = processes_matching(needle)
    while left and time.monotonic() < deadline:
        time.sleep(0.1)
        left = processes_matching(needle)
    return left


def read_report(path: Path) -> dict:
    return json.loads(Path(path).read_text())


def spawn_team(scenario: Path, tmp_path: Path, *extra: str, timeout: float = 60.0,
               gone_within: float = 5.0) -> tuple[subprocess.CompletedProcess, dict]:
    """``swarmpose spawn SCENARIO --json`` in its own namespace; asserts that no process of it is left
    ``gone_within`` seconds after it returned, and returns (the completed process, the report)."""
    ns = unique_namespace()
    report = tmp_path / f"{ns}.json"
    proc = swarmpose("spawn", str(scenario), "--namespace", ns, "--json", str(report), "--timeout", str(timeout),
                     *extra, timeout=timeout + 60)
    assert wait_until_gone(ns, gone_within) == [], "spawn left processes behind"
    assert report.exists(), proc.stdout + proc.stderr
    return proc, read_report(report)


def distance_to_equilibrium_set(scenario: Path, report: dict, mode: str = "pose") -> float:
    """The reported estimates' relative distance to the simulator's own Theorem 3 set, computed
    from the scenario file (not from what the network said)."""
    from swarmpose.consensus.problem import build_problem, evaluate
    from swarmpose.problem.scenario import load_scenario

    problem = build_problem(load_scenario(scenario), mode=mode)
    est = sorted(report["estimates"], key=lambda e: e["id"])
    return evaluate(problem, np.array([e["t"] for e in est]), np.array([e["x"] for e in est]), False).distance
