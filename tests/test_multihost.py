"""A team across three "machines": Linux network namespaces joined by a bridge.

Each of three namespaces is a host running its own router (the routers linked in a full
mesh) and four agents of a 12-agent random-geometric scenario; the observer runs in a
fourth.  Everything runs from ``swarmpose deploy plan`` output with TLS, mutual TLS,
user/password and access control on.  The team converges; then one host's link goes
down (``ip link set ... down`` on its switch port): the observer sees exactly that host's
agents leave; the link comes back: they rejoin and the team converges again.

The bridge lives in a "switch" namespace of its own, so nothing is added to the root
namespace and no traffic leaves the namespaces this test creates (10.231.x.0/24).  Every
namespace and process is removed afterwards, also on failure; namespaces left behind by
a killed run (their creator's pid is gone) are swept at the start.  ``ip netns exec``
execs its command, so the children's parent is this process and ``--watch-parent`` still
works; the fixture also kills whatever is left in its namespaces.

The host namespaces use ``net.ipv4.tcp_retries2 = 3``, as docs/deployment.md recommends
for routers with TLS links: Zenoh 1.10 closes a TLS link whose peer vanished with data in
flight only when the kernel gives the TCP connection up (~15 min by default).
"""

from __future__ import annotations

import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable
from pathlib import Path

import pytest

from swarmpose.problem.scenario import save_scenario
from swarmpose.tools.cli import main as cli_main
from swarmpose.tools.deployment.runner import PlanGroup, load_plan, observer_command
from swarmpose.tools.scenarios import generators
from tests.runtime_helpers import REPO, read_report, unique_namespace

pytestmark = pytest.mark.processes

HOSTS = ("alpha", "beta", "gamma")
PREFIX = "swarmpose-"
TOL = 1e-6
TCP_RETRIES2 = 3


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check, timeout=10)


def _netns_unavailable() -> str | None:
    """Why this test cannot run here, or None."""
    if shutil.which("ip") is None:
        return "`ip` (iproute2) is not installed"
    if os.geteuid() != 0:
        return "creating network namespaces needs root"
    probe = f"{PREFIX}{os.getpid()}-probe"
    result = _ip("netns", "add", probe, check=False)
    if result.returncode != 0:
        return f"`ip netns add` is not permitted here: {result.stderr.strip()}"
    _ip("netns", "del", probe, check=False)
    return None


def _kill_and_delete(namespace: str) -> None:
    """SIGKILL whatever still runs in ``namespace`` (only processes this test put there), then delete it."""
    pids = _ip("netns", "pids", namespace, check=False).stdout.split()
    for pid in pids:
        try:
            os.kill(int(pid), signal.SIGKILL)
        except ProcessLookupError:
            pass
    _ip("netns", "del", namespace, check=False)


def _sweep_stale() -> None:
    """Remove namespaces of earlier runs whose creating process no longer exists."""
    for line in _ip("netns", "list", check=False).stdout.splitlines():
        name = line.split()[0] if line.split() else ""
        m = re.match(rf"{PREFIX}(\d+)-", name)
        if m and not Path(f"/proc/{m.group(1)}").exists():
            _kill_and_delete(name)


class Lab:
    """Host namespaces with one interface each on a bridge in a switch namespace."""

    def __init__(self, hosts: list[str]) -> None:
        self.tag = f"{PREFIX}{os.getpid()}-{uuid.uuid4().hex[:6]}"
        self.switch = f"{self.tag}-sw"
        self.ns = {h: f"{self.tag}-{h}" for h in hosts}
        octet = random.randrange(256)
        self.address = {h: f"10.231.{octet}.{k + 1}" for k, h in enumerate(hosts)}
        self.port = {h: f"p{k}" for k, h in enumerate(hosts)}
        self.created: list[str] = []

    def build(self) -> None:
        for name in (self.switch, *self.ns.values()):
            _ip("netns", "add", name)
            self.created.append(name)
        _ip("-n", self.switch, "link", "add", "br0", "type", "bridge")
        _ip("-n", self.switch, "link", "set", "br0", "up")
        for host, ns in self.ns.items():
            _ip("-n", self.switch, "link", "add", self.port[host], "type", "veth", "peer", "name", "eth0", "netns", ns)
            _ip("-n", self.switch, "link", "set", self.port[host], "master", "br0", "up")
            _ip("-n", ns, "addr", "add", f"{self.address[host]}/24", "dev", "eth0")
            _ip("-n", ns, "link", "set", "eth0", "up")
            _ip("-n", ns, "link", "set", "lo", "up")
            # What docs/deployment.md recommends for routers with TLS links: give up a TCP
            # connection whose peer vanished after ~7 s, not ~15 min (zenoh 1.10 closes such a
            # TLS link only then).
            subprocess.run(["ip", "netns", "exec", ns, "sysctl", "-q", "-w", f"net.ipv4.tcp_retries2={TCP_RETRIES2}"],
                           check=True, timeout=10)

    def set_link(self, host: str, up: bool) -> None:
        _ip("-n", self.switch, "link", "set", self.port[host], "up" if up else "down")

    def exec_prefix(self, host: str) -> list[str]:
        return ["ip", "netns", "exec", self.ns[host]]

    def close(self) -> None:
        for name in reversed(self.created):
            _kill_and_delete(name)


@pytest.fixture()
def lab():
    reason = _netns_unavailable()
    if reason:
        pytest.skip(f"multi-host test needs Linux network namespaces: {reason}")
    _sweep_stale()
    lab = Lab([*HOSTS, "obs"])
    try:
        lab.build()
        yield lab
    finally:
        lab.close()
    left = [n for n in _ip("netns", "list", check=False).stdout.split() if n.startswith(lab.tag)]
    assert left == [], f"namespaces left behind: {left}"


class Stream:
    """The JSON lines of the streaming observer, read on a thread."""

    def __init__(self, popen: subprocess.Popen[str]) -> None:
        self.popen = popen
        self.lines: list[dict] = []
        self.other: list[str] = []  # anything else it printed (errors), for the failure message
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        assert self.popen.stdout is not None  # the observer is started with stdout=PIPE
        for line in self.popen.stdout:
            if line.startswith("{"):
                self.lines.append(json.loads(line))
            else:
                self.other.append(line.rstrip())

    def wait(self, predicate: Callable[[dict], bool], timeout: float, what: str) -> dict:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.lines and predicate(self.lines[-1]):
                return self.lines[-1]
            if self.popen.poll() is not None:
                break
            time.sleep(0.05)
        last = self.lines[-1] if self.lines else None
        raise AssertionError(f"{what} not seen within {timeout:g} s; last observation: {last}; "
                             f"observer exit code {self.popen.poll()}, output: {self.other[-5:]}")

    def stop(self) -> None:
        """SIGTERM, then SIGKILL after 5 s, by its pid (nothing once it has ended)."""
        if self.popen.poll() is not None:
            return
        self.popen.terminate()
        try:
            self.popen.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            self.popen.wait()


def _inventory(lab: Lab, namespace: str) -> str:
    hosts = "".join(f'[[hosts]]\nname = "{h}"\naddress = "{lab.address[h]}"\n'
                    f'agents = {list(range(4 * k, 4 * k + 4))}\n\n'
                    for k, h in enumerate(HOSTS))
    return (f'namespace = "{namespace}"\nswarmpose = "swarmpose"\n\n'
            "[security]\ntls = true\nmtls = true\nauth = true\nacl = true\n\n"
            f'{hosts}[observer]\nrouter = "alpha"\n')


def _converged(line: dict) -> bool:
    return line["alive"] == list(range(12)) and line["distance"] is not None and line["distance"] < TOL


def test_team_on_three_hosts_rides_out_a_link_down(lab, tmp_path):
    namespace = unique_namespace("mh")
    save_scenario(generators.random_geometric(12, seed=3), tmp_path / "team.json")
    (tmp_path / "inventory.toml").write_text(_inventory(lab, namespace))
    out = tmp_path / "plan"
    assert cli_main(["deploy", "plan", str(tmp_path / "inventory.toml"), "--scenario", str(tmp_path / "team.json"),
                     "--out", str(out)]) == 0
    plan = load_plan(out)
    hosts = {h["name"]: h for h in plan["hosts"]}
    gamma_agents = hosts["gamma"]["agents"]
    stream = None
    with PlanGroup(str(tmp_path / "logs")) as group:
        try:
            routers = [group.start_planned(f"router-{h}", hosts[h]["router"], out / h, lab.exec_prefix(h))
                       for h in HOSTS]
            for router in routers:
                group.wait_for_line(router, "listening on", 15)
            for h in HOSTS:
                for agent, argv in hosts[h]["agent_commands"].items():
                    group.start_planned(f"agent-{agent}", argv, out / h, lab.exec_prefix(h))
            observer_dir = out / "observer"
            watch = subprocess.Popen(
                # The plan's observer flags (configuration, namespace, credentials), streaming.
                [*lab.exec_prefix("obs"), sys.executable, "-m", "tests.netns_observer",
                 *(a for a in plan["observer"]["command"][2:] if a != "--dashboard"), "--timeout", "80"],
                cwd=observer_dir, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                env={**os.environ, "PYTHONPATH": str(REPO), "PYTHONUNBUFFERED": "1"})
            stream = Stream(watch)

            first = stream.wait(_converged, 45, "the team converged with all 12 agents alive")

            lab.set_link("gamma", up=False)
            down_at = stream.lines[-1]["t"]
            cut = stream.wait(lambda line: line["alive"] == list(range(8)), 15, "gamma's agents leaving")
            leaves = {a for t, kind, a in cut["events"] if kind == "leave" and t >= down_at}
            assert leaves == set(gamma_agents)

            lab.set_link("gamma", up=True)
            up_at = stream.lines[-1]["t"]
            back = stream.wait(_converged, 30, "the team reconverged after the link came back")
            joins = {a for t, kind, a in back["events"] if kind == "join" and t >= up_at}
            assert joins == set(gamma_agents)
            left_s = max(t for t, kind, a in cut["events"] if kind == "leave" and t >= down_at) - down_at
            joined_s = max(t for t, kind, a in back["events"] if kind == "join" and t >= up_at) - up_at
            relinks = sum((tmp_path / "logs" / f"router-{h}.log").read_text().count("without its declarations")
                          for h in HOSTS)  # routers that found a link back without its state (docs/deployment.md)
            print(f"converged after {first['t']:.1f} s; link down: all of gamma's agents left after {left_s:.1f} s; "
                  f"link up: rejoined after {joined_s:.1f} s, reconverged after {back['t'] - up_at:.1f} s; "
                  f"{relinks} router relinks")

            assert not group.crashed(), [c.tail(5) for c in group.crashed()]
            # Its work done, the streaming observer stops: on a saturated host a second observer judging
            # the same team takes CPU from the verdict's observer while it starts (a stress-mode failure,
            # 2026-12-24: its first poll came 25.5 s after it started, and it had no report at 45 s).
            stream.stop()
            # The plan's own observer command, from the fourth namespace, gives the verdict.
            report_path = tmp_path / "report.json"
            verdict = group.start_planned("observer", observer_command(plan, str(report_path), 30.0, TOL), observer_dir,
                                          lab.exec_prefix("obs"))
            try:
                code: int | None = verdict.popen.wait(timeout=45)
            except subprocess.TimeoutExpired:
                # Seen under heavy load: the observer wrote its report but its Zenoh session hung at
                # interpreter exit (an open question in docs/deployment.md). Judge by the report.
                verdict.popen.kill()
                code = 0 if report_path.exists() else None
            assert code == 0, verdict.tail(10)
            report = read_report(report_path)
            assert report["converged"] and report["agents"] == 12 and report["alive"] == 12
            # a partition may deliver a few old states after newer ones (counted as replays);
            # nothing else may be rejected: no rogue or malformed message reached an agent
            assert set(report["messages"]["dropped_by_reason"]) <= {"replay"}, report["messages"]["dropped_by_reason"]
        finally:
            if stream is not None:
                stream.stop()
