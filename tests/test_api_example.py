"""README's Python API example, run as written (a program of its own, from a temporary directory)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.runtime_helpers import REPO


def readme_api_example() -> str:
    """The first ``python`` block of README's "Python API" section."""
    text = (REPO / "README.md").read_text()
    section = text[text.index("## Python API"):]
    match = re.search(r"```python\n(.*?)```", section, re.S)
    assert match is not None, "README's Python API section has no python block"
    return match.group(1)


@pytest.mark.processes
def test_the_readme_api_example_runs_as_written(tmp_path: Path) -> None:
    program = tmp_path / "example.py"
    program.write_text(readme_api_example())
    proc = subprocess.run([sys.executable, str(program)], cwd=tmp_path, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lines = proc.stdout.splitlines()
    assert any(line.startswith("solve: f = ") for line in lines)
    assert any(line.startswith("simulate: converged") for line in lines)
    assert any(line.startswith("spawn: converged") for line in lines)
    assert any(line.startswith("observe: converged") for line in lines)
