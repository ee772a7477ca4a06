"""One import root: the distribution installs only ``swarmpose``, its package list names every
folder of the tree, and neither the CLI nor its children can be shadowed by the working directory."""

from __future__ import annotations

import importlib.metadata
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import swarmpose
from swarmpose.tools.launch.processes import cli_command
from tests.runtime_helpers import REPO, read_report, unique_namespace, wait_until_gone

ROOTS = {"node": "swarmpose", "tools": "swarmpose.tools", "router": "swarmpose.router"}


def _pyproject() -> dict:
    return tomllib.loads((REPO / "pyproject.toml").read_text())


def test_the_package_list_names_every_folder_of_the_tree_and_nothing_else() -> None:
    folders = {prefix + "".join(f".{part}" for part in init.parent.relative_to(REPO / root).parts)
               for root, prefix in ROOTS.items() for init in (REPO / root).rglob("__init__.py")}
    setuptools = _pyproject()["tool"]["setuptools"]
    assert set(setuptools["packages"]) == folders
    assert setuptools["package-dir"] == {"swarmpose": "node", "swarmpose.tools": "tools", "swarmpose.router": "router"}


def test_the_distribution_installs_one_top_level_package() -> None:
    top_level = importlib.metadata.distribution("swarmpose").read_text("top_level.txt")
    assert top_level is not None and top_level.split() == ["swarmpose"]
    assert swarmpose.__version__ == _pyproject()["project"]["version"]


def test_every_public_name_imports_and_the_root_import_stays_light() -> None:
    for name in swarmpose.__all__:
        assert getattr(swarmpose, name) is not None, name
    probe = "import sys, swarmpose; print(sorted(m for m in ('scipy', 'zenoh', 'swarmpose.tools') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_children_are_started_by_module_path_under_the_root() -> None:
    assert cli_command("agent", "--id", "1")[1:3] == ["-m", "swarmpose.runtime.main"]
    assert cli_command("router")[1:3] == ["-m", "swarmpose.router.main"]
    assert cli_command("observe")[1:3] == ["-m", "swarmpose.tools.cli"]


def _decoy(tmp_path: Path) -> Path:
    """A working directory with its own ``node``, ``tools`` and ``router`` packages that break on import."""
    decoy = tmp_path / "decoy"
    for name in ROOTS:
        (decoy / name).mkdir(parents=True)
        (decoy / name / "__init__.py").write_text(f"raise ImportError('the decoy {name} package was imported')\n")
    return decoy


def test_commands_and_entry_points_ignore_packages_in_the_working_directory(tmp_path: Path) -> None:
    decoy = _decoy(tmp_path)
    for argv in (["-m", "swarmpose.tools.cli", "--version"], ["-m", "swarmpose.runtime.main", "--help"],
                 ["-m", "swarmpose.router.main", "--help"]):
        proc = subprocess.run([sys.executable, *argv], cwd=decoy, capture_output=True, text=True, timeout=60)
        assert proc.returncode == 0 and "decoy" not in proc.stdout + proc.stderr, proc.stderr


@pytest.mark.processes
def test_a_team_spawned_from_a_directory_with_decoy_packages_converges(tmp_path: Path, ring: Path) -> None:
    decoy = _decoy(tmp_path)
    ns = unique_namespace()
    report = tmp_path / "report.json"
    proc = subprocess.run([sys.executable, "-m", "swarmpose.tools.cli", "spawn", str(ring), "--namespace", ns,
                           "--json", str(report), "--timeout", "60"], cwd=decoy, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert read_report(report)["converged"]
    assert wait_until_gone(ns, 5.0) == []
