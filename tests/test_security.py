"""TLS + user/password + access control, for real: a router and clients on loopback.

The router runs from a one-host ``deploy plan`` with every protection on (TLS, mutual
TLS, user/password, swarmpose's access-control policy).  (a) wrong credentials, no
credentials, an untrusted client certificate, a client that does not trust the router and
plain TCP are all refused, while the right credentials connect; (b) an authenticated
observer cannot publish a state, serve measurements or declare a liveliness token, and an
agent cannot publish as another; (c) during a real run, a rogue process hammering the
router injects nothing: every agent's counters show no drop at all (so every message it
received came from a neighbour) and the team converges to the simulator's Theorem 3
equilibrium, as a clean run does.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
import zenoh

from swarmpose.consensus.problem import build_problem, evaluate
from swarmpose.errors import SwarmposeError
from swarmpose.problem.scenario import load_scenario, save_scenario
from swarmpose.runtime import zconfig
from swarmpose.runtime.security import Security
from swarmpose.tools.deployment.certs import make_pki
from swarmpose.tools.deployment.inventory import SecuritySpec
from swarmpose.tools.deployment.runner import PlanGroup, observer_command, write_loopback_plan
from swarmpose.tools.scenarios import generators
from tests.runtime_helpers import REPO, eventually, read_report, unique_namespace, wait_until_gone

pytestmark = pytest.mark.processes

ALL_ON = SecuritySpec(tls=True, mtls=True, auth=True, acl=True)
REFUSE_TIMEOUT_MS = 1500


class SecureSite:
    """A planned one-host deployment with its router running; credentials of its users by name."""

    def __init__(self, root: Path, group: PlanGroup, plan: dict) -> None:
        self.root = root
        self.group = group
        self.plan = plan
        self.namespace = plan["namespace"]
        self.endpoint = f"tls/127.0.0.1:{plan['port']}"
        self.host = root / "local"

    def password(self, user: str) -> str:
        directory = self.root / "observer" if user == "observer" else self.host
        name = f"{user}.password"
        return (directory / "secrets" / name).read_text().strip()

    def security(self, user: str | None, password: str | None = None) -> Security:
        """Valid TLS material of ``user`` (the observer's, or the host's client certificate)."""
        if user == "observer":
            tls = self.root / "observer" / "tls"
            cert, key = tls / "observer.pem", tls / "observer-key.pem"
        else:
            tls = self.host / "tls"
            cert, key = tls / "clients-local.pem", tls / "clients-local-key.pem"
        return Security(tls_ca=str(tls / "ca.pem"), tls_cert=str(cert), tls_key=str(key), user=user,
                        password=password if password is not None else (self.password(user) if user else None))

    def open(self, security: Security, endpoint: str | None = None) -> zenoh.Session:
        conf = zconfig.client_config([endpoint or self.endpoint], connect_timeout_ms=REFUSE_TIMEOUT_MS,
                                     security=security)
        return zconfig.open_session(conf, "test client")


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    root = tmp_path_factory.mktemp("secure")
    scenario = generators.paper_ring(5, seed=1)
    save_scenario(scenario, root / "ring.json")
    plan = write_loopback_plan(scenario, root / "plan", ALL_ON, unique_namespace("sec"))
    with PlanGroup(str(root / "logs")) as group:
        host = plan["hosts"][0]
        router = group.start_planned("router", host["router"], root / "plan" / host["dir"])
        group.wait_for_line(router, "listening on", 15)
        yield SecureSite(root / "plan", group, plan)
    assert wait_until_gone(plan["namespace"], 5.0) == []


@pytest.fixture(scope="module")
def rogue_pki(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A second, untrusted CA with its own router and client certificates."""
    directory = tmp_path_factory.mktemp("rogue-pki")
    make_pki(directory, {"router-local": []}, ["clients-local"])
    return directory


def _refused_and_accepted(site: SecureSite, attempts: dict[str, tuple[Security, str | None]]) -> dict[str, bool]:
    """Try every attempt at once; returns name → whether a session opened."""
    def attempt(item):
        name, (security, endpoint) = item
        try:
            with site.open(security, endpoint):
                return name, True
        except SwarmposeError:
            return name, False

    with ThreadPoolExecutor(len(attempts)) as pool:
        return dict(pool.map(attempt, attempts.items()))


def test_wrong_credentials_and_untrusted_certificates_are_refused(site, rogue_pki):
    good = site.security("agent-0")
    tcp_endpoint = site.endpoint.replace("tls/", "tcp/")
    attempts = {
        "valid": (good, None),
        "wrong password": (site.security("agent-0", password="not-the-password"), None),
        "unknown user": (site.security("mallory", password="whatever"), None),
        "no credentials": (Security(tls_ca=good.tls_ca, tls_cert=good.tls_cert, tls_key=good.tls_key), None),
        "untrusted client certificate": (Security(tls_ca=good.tls_ca, tls_cert=str(rogue_pki / "clients-local.pem"),
                                                  tls_key=str(rogue_pki / "clients-local-key.pem"),
                                                  user="agent-0", password=good.password), None),
        "no client certificate": (Security(tls_ca=good.tls_ca, user="agent-0", password=good.password), None),
        "router not trusted": (Security(tls_ca=str(rogue_pki / "ca.pem"), tls_cert=good.tls_cert,
                                        tls_key=good.tls_key, user="agent-0", password=good.password), None),
        "plain tcp": (Security(user="agent-0", password=good.password), tcp_endpoint),
    }
    opened = _refused_and_accepted(site, attempts)
    assert opened == {name: name == "valid" for name in attempts}


def _collect(session: zenoh.Session, key: str) -> list[bytes]:
    got: list[bytes] = []
    session.declare_subscriber(key, lambda sample: got.append(sample.payload.to_bytes()))
    return got


def test_observer_cannot_publish_and_an_agent_cannot_speak_for_another(site):
    prefix = f"swarmpose/{site.namespace}"
    with site.open(site.security("agent-0")) as a0, site.open(site.security("agent-1")) as a1, \
            site.open(site.security("observer")) as obs:
        heard_by_a0 = _collect(a0, f"{prefix}/agent/*/state")
        heard_by_obs = _collect(obs, f"{prefix}/agent/*/state")
        time.sleep(0.5)  # let the subscriptions reach the router
        obs.put(f"{prefix}/agent/1/state", b"observer")            # denied: observers never publish
        a0.put(f"{prefix}/agent/1/state", b"agent-0 as agent-1")   # denied: only under its own id
        a1.put(f"{prefix}/agent/1/state", b"agent-1")              # allowed
        assert eventually(lambda: b"agent-1" in heard_by_a0 and b"agent-1" in heard_by_obs, 3.0)
        time.sleep(0.3)
        # (A session's own puts reach its own subscribers without the router: look at the others'.)
        assert b"observer" not in heard_by_a0
        assert b"agent-0 as agent-1" not in heard_by_obs

        # Queryables and liveliness tokens: the agent's are served, the observer's are not.
        obs.declare_queryable(f"{prefix}/agent/7/meas", lambda q: q.reply(f"{prefix}/agent/7/meas", b"fake"))
        a1.declare_queryable(f"{prefix}/agent/1/meas", lambda q: q.reply(f"{prefix}/agent/1/meas", b"real"))
        obs_token = obs.liveliness().declare_token(f"{prefix}/alive/7")
        a1_token = a1.liveliness().declare_token(f"{prefix}/alive/1")
        time.sleep(0.5)
        replies = [r.ok.payload.to_bytes() for r in a0.get(f"{prefix}/agent/*/meas", timeout=1.0) if r.ok]
        alive = sorted(str(r.ok.key_expr) for r in a0.liveliness().get(f"{prefix}/alive/*", timeout=1.0) if r.ok)
        obs_token.undeclare()
        a1_token.undeclare()
    assert replies == [b"real"]
    assert alive == [f"{prefix}/alive/1"]


def test_a_rogue_process_injects_nothing_into_a_running_team(site, rogue_pki, tmp_path):
    host = site.plan["hosts"][0]
    for agent, argv in host["agent_commands"].items():
        site.group.start_planned(f"agent-{agent}", argv, site.host)
    good = site.security("agent-0")
    spec = {
        "endpoint": site.endpoint, "namespace": site.namespace, "ids": [0, 1, 2, 3, 4], "extra_id": 9,
        "duration_s": 5.0,
        "attempts": [
            {"name": "wrong password", "tls_ca": good.tls_ca, "tls_cert": good.tls_cert, "tls_key": good.tls_key,
             "user": "agent-0", "password": "guess"},
            {"name": "no credentials", "tls_ca": good.tls_ca, "tls_cert": good.tls_cert, "tls_key": good.tls_key},
            {"name": "untrusted certificate", "tls_ca": good.tls_ca, "tls_cert": str(rogue_pki / "clients-local.pem"),
             "tls_key": str(rogue_pki / "clients-local-key.pem"), "user": "agent-0", "password": good.password},
            {"name": "plain tcp", "endpoint": site.endpoint.replace("tls/", "tcp/"), "user": "agent-0",
             "password": good.password},
            # Valid observer credentials: it gets a session, but the ACL drops all it sends.
            {"name": "observer", "tls_ca": good.tls_ca, "tls_cert": str(site.root / "observer/tls/observer.pem"),
             "tls_key": str(site.root / "observer/tls/observer-key.pem"), "user": "observer",
             "password": site.password("observer")},
        ],
    }
    spec_path = tmp_path / "rogue.json"
    spec_path.write_text(json.dumps(spec))
    rogue = subprocess.Popen([sys.executable, "-m", "tests.rogue_client", str(spec_path)], cwd=REPO,
                             stdout=subprocess.PIPE, text=True)
    try:
        report_path = tmp_path / "report.json"
        observer = site.group.start_planned("observer", observer_command(site.plan, str(report_path), 60.0, 1e-6),
                                            site.root / "observer")
        observer.popen.wait(timeout=90)
        rogue_out, _ = rogue.communicate(timeout=30)
    finally:
        if rogue.poll() is None:
            rogue.kill()
            rogue.wait()
    assert observer.popen.returncode == 0, observer.tail(10)
    report = read_report(report_path)
    rogue_result = json.loads(rogue_out.strip().splitlines()[-1])

    # The rogue really tried, the whole time, and never got a session without valid credentials.
    assert rogue_result["published"] > 0 and rogue_result["connected"]["observer"] > 0
    assert all(rogue_result["refused"][a] > 0 and rogue_result["connected"][a] == 0
               for a in ("wrong password", "no credentials", "untrusted certificate", "plain tcp"))
    # Nothing got in: the team is exactly its five agents, every counter is clean...
    assert report["converged"] and report["agents"] == 5 and report["alive"] == 5
    assert {e["agent"] for e in report["events"]} == {0, 1, 2, 3, 4}
    assert sorted(report["faults"]) == ["0", "1", "2", "3", "4"]
    for counters in report["faults"].values():
        assert counters["received"] > 0 and counters["dropped"] == {}
    assert report["messages"]["dropped"] == 0
    # ...and it converged to the Theorem 3 equilibrium of the scenario file itself (not the network's).
    est = sorted(report["estimates"], key=lambda e: e["id"])
    t = np.array([e["t"] for e in est])
    x = np.array([e["x"] for e in est])
    problem = build_problem(load_scenario(site.root.parent / "ring.json"), mode="pose")
    assert evaluate(problem, t, x, mean_preserving=False).distance < 1e-6
