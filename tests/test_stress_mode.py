"""Stress mode (``SWARMPOSE_STRESS``, tests/conftest.py): a ``processes`` test runs beside busy
processes that really burn CPU, a plain test without them, and none is left once the test is over."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import stress_processes
from tests.runtime_helpers import processes_matching

REPO = Path(__file__).resolve().parents[1]
INNER = '''
import os, time
import pytest
from tests.runtime_helpers import processes_matching

def cpu_seconds(pid):
    fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

@pytest.mark.processes
def test_beside_busy_processes():
    burners = [int(line.split(":")[0]) for line in processes_matching("while True: pass")]
    assert len(burners) == 2
    before = sum(cpu_seconds(p) for p in burners)
    time.sleep(1.0)
    assert sum(cpu_seconds(p) for p in burners) - before > 0.3  # they run (2 of them, on a loaded box too)

def test_without_them():
    assert processes_matching("while True: pass") == []
'''


def test_the_count_comes_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    for value, count in (("", 0), ("0", 0), ("1", os.cpu_count() or 2), ("3", 3)):
        monkeypatch.setenv("SWARMPOSE_STRESS", value)
        assert stress_processes() == count
    monkeypatch.setenv("SWARMPOSE_STRESS", "lots")
    with pytest.raises(pytest.UsageError, match="SWARMPOSE_STRESS='lots'"):
        stress_processes()


def test_busy_processes_run_beside_process_tests_and_are_stopped(tmp_path: Path) -> None:
    if processes_matching("while True: pass"):
        pytest.skip("another stress-mode run is going on on this machine")
    (tmp_path / "test_inner.py").write_text(INNER)
    (tmp_path / "conftest.py").write_text("from tests.conftest import stress  # noqa: F401  (the fixture under test)\n")
    (tmp_path / "pytest.ini").write_text("[pytest]\nmarkers =\n    processes: real processes\n")
    env = {**os.environ, "SWARMPOSE_STRESS": "2", "PYTHONPATH": str(REPO)}
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "test_inner.py"],
                          cwd=tmp_path, capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "2 passed" in proc.stdout
    assert processes_matching("while True: pass") == []
