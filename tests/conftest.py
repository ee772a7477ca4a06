"""Shared fixtures of the swarmpose test suite.

* ``dataset``: ``dataset(name) -> Path`` of a benchmark g2o file: the small ones shipped in
  ``tests/data`` (README there: origin, checksums), the large ones from ``../shared/datasets``
  next to the repository — a test that needs one of those is skipped, with the path in the
  reason, when it is absent (e.g. on a bare clone);
* ``datasets_dir``: ``../shared/datasets`` itself (skip when absent).
* ``scenario_file``: a factory writing a generated scenario into ``tmp_path``.
* ``g2o_file``: a factory writing g2o text into ``tmp_path``.
* ``run_cli``: runs ``swarmpose …`` in-process and returns ``(code, stdout, stderr)``;
* stress mode: with ``SWARMPOSE_STRESS=1`` in the environment, every test marked ``processes``
  runs while one CPU-bound process per core (``SWARMPOSE_STRESS=N``: N of them) keeps the machine
  saturated, as a busy CI machine or a robot's computer is (docs/runtime.md, "Testing under load").
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

DATASETS_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "datasets"
SHIPPED_DIR = Path(__file__).resolve().parent / "data"


def dataset_path(name: str) -> Path:
    """A benchmark file shipped in ``tests/data``, else in ``../shared/datasets``, else skip saying where."""
    for folder in (SHIPPED_DIR, DATASETS_DIR):
        if (folder / name).is_file():
            return folder / name
    pytest.skip(f"{name} is not shipped in {SHIPPED_DIR} and {DATASETS_DIR} is absent (it sits next to the "
                "repository)")


@pytest.fixture(scope="session")
def dataset() -> Callable[[str], Path]:
    """``dataset(name) -> Path`` (:func:`dataset_path`)."""
    return dataset_path


@pytest.fixture(scope="session")
def datasets_dir() -> Path:
    """The shared benchmark folder, or skip with the path that was looked for."""
    if not DATASETS_DIR.is_dir():
        pytest.skip(f"shared datasets folder not found at {DATASETS_DIR} (it sits next to the repository)")
    return DATASETS_DIR


@pytest.fixture
def scenario_file(tmp_path: Path) -> Callable[..., Path]:
    """``scenario_file(kind="paper-ring", name=None, **generator_kwargs) -> Path``.

    ``kind`` is ``paper-ring``, ``grid`` (kwargs ``width``, ``height``) or
    ``random-geometric``; the scenario is saved as ``tmp_path/<name or kind>.json``.
    """
    from swarmpose.problem.scenario import Scenario, save_scenario
    from swarmpose.tools.scenarios import generators

    makers: dict[str, Callable[..., Scenario]] = {
        "paper-ring": generators.paper_ring, "grid": generators.grid, "random-geometric": generators.random_geometric,
    }

    def make(kind: str = "paper-ring", name: str | None = None, **kwargs: Any) -> Path:
        scenario = makers[kind](**kwargs)
        path = tmp_path / f"{name or kind}.json"
        save_scenario(scenario, path)
        return path

    return make


@pytest.fixture
def g2o_file(tmp_path: Path) -> Callable[..., Path]:
    """``g2o_file(lines, name="graph.g2o") -> Path``: write lines (a list or a str) to a file."""

    def make(lines: list[str] | str, name: str = "graph.g2o") -> Path:
        text = lines if isinstance(lines, str) else "\n".join(lines) + "\n"
        path = tmp_path / name
        path.write_text(text)
        return path

    return make


@pytest.fixture
def run_cli(capsys: pytest.CaptureFixture[str]) -> Callable[..., tuple[int, str, str]]:
    """Run ``swarmpose.tools.cli.main(argv)`` in-process; returns ``(exit code, stdout, stderr)``."""
    from swarmpose.tools.cli import main

    def run(*argv: str) -> tuple[int, str, str]:
        capsys.readouterr()
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exc:  # argparse errors, --help, --version
            code = exc.code if isinstance(exc.code, int) else 1
        out, err = capsys.readouterr()
        return code, out, err

    return run


def swarmpose_command() -> list[str]:
    """The ``swarmpose`` console script of this interpreter (beside it, else on PATH), or
    ``python -m swarmpose.tools.cli`` when the package is not installed as a distribution."""
    beside = Path(sys.executable).with_name("swarmpose")
    exe = str(beside) if beside.is_file() else shutil.which("swarmpose")
    return [exe] if exe else [sys.executable, "-m", "swarmpose.tools.cli"]


@pytest.fixture
def run_process() -> Callable[..., subprocess.CompletedProcess[str]]:
    """Run ``swarmpose …`` as a real subprocess (text mode, output captured)."""

    def run(*argv: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            swarmpose_command() + [str(a) for a in argv], capture_output=True, text=True, timeout=120, cwd=cwd
        )

    return run


@pytest.fixture
def ring(tmp_path: Path) -> Path:
    """The consensus paper's 5-agent ring (seed 1) as a scenario file."""
    from swarmpose.problem.scenario import save_scenario
    from swarmpose.tools.scenarios import generators

    path = tmp_path / "ring.json"
    save_scenario(generators.paper_ring(5, seed=1), path)
    return path


def stress_processes() -> int:
    """How many CPU-bound processes stress mode runs beside each process test (0: stress mode off)."""
    value = os.environ.get("SWARMPOSE_STRESS", "").strip()
    if value in ("", "0"):
        return 0
    if value == "1":
        return os.cpu_count() or 2
    if not value.isdigit():
        raise pytest.UsageError(f"SWARMPOSE_STRESS={value!r}: expected 1 (one busy process per core) or a count")
    return int(value)


@pytest.fixture(autouse=True)
def stress(request: pytest.FixtureRequest) -> Iterator[None]:
    """In stress mode, keep every core busy while a ``processes`` test runs; stop them, by pid, after it."""
    count = stress_processes() if request.node.get_closest_marker("processes") else 0
    burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"], start_new_session=True,
                                stdin=subprocess.DEVNULL) for _ in range(count)]
    try:
        yield
    finally:
        for burner in burners:
            os.killpg(burner.pid, signal.SIGKILL)
            burner.wait()
