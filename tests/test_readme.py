"""Every README command runs as written: each ``bash`` block, in order, line by line, in one temporary
directory beside links to the clone's ``tests/data`` and ``deploy`` (README, "A tour"), with the exit
code a trailing ``# exit N`` names (else 0).  A block preceded by ``<!-- readme-test: skip (reason) -->``
is not run; the reason is required."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BLOCK = re.compile(r"(?:<!-- readme-test: skip \((?P<reason>[^)]*)\) -->\n)?```bash\n(?P<body>.*?)```", re.DOTALL)
EXPECTED = re.compile(r"#\s*exit (\d+)\b")
COMMAND_TIMEOUT_S = 600.0


@dataclass(frozen=True)
class Block:
    line: int  # the line of the opening fence in README.md
    commands: tuple[str, ...]
    skip: str | None


def readme_blocks(text: str) -> list[Block]:
    """The README's bash blocks, their commands (continuation lines joined) and skip reasons."""
    blocks = []
    for match in BLOCK.finditer(text):
        commands, pending = [], ""
        for raw in match["body"].splitlines():
            pending += raw.rstrip()
            if pending.endswith("\\"):
                pending = pending[:-1] + " "
                continue
            if pending.strip():
                commands.append(pending.strip())
            pending = ""
        line = text.count("\n", 0, match.start("body"))
        blocks.append(Block(line, tuple(commands), match["reason"]))
    return blocks


def expected_exit(command: str) -> int:
    found = EXPECTED.search(command)
    return int(found.group(1)) if found else 0


def test_the_readme_blocks_are_found_and_every_skip_says_why() -> None:
    blocks = readme_blocks((REPO / "README.md").read_text())
    run = [b for b in blocks if b.skip is None]
    assert len(run) >= 6 and sum(len(b.commands) for b in run) >= 25
    assert all(b.skip.strip() for b in blocks if b.skip is not None)
    assert sum(b.skip is not None for b in blocks) <= 4  # the two set-up commands, hand-run processes, benchmarks
    assert {expected_exit(c) for b in run for c in b.commands} >= {0, 1, 4}


@pytest.mark.processes
def test_every_readme_command_runs_as_written(tmp_path: Path) -> None:
    """The commands in order (later ones use earlier ones' files); each must end with its exit code."""
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "data").symlink_to(REPO / "tests" / "data")
    (tmp_path / "deploy").symlink_to(REPO / "deploy")
    (tmp_path / "home").mkdir()
    env = {**os.environ, "HOME": str(tmp_path / "home"),  # evo writes its settings under HOME
           "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
    for block in readme_blocks((REPO / "README.md").read_text()):
        if block.skip is not None:
            continue
        for command in block.commands:
            proc = subprocess.run(["bash", "-c", command], cwd=tmp_path, env=env, capture_output=True, text=True,
                                  timeout=COMMAND_TIMEOUT_S, start_new_session=True)
            output = f"{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}"
            where = f"README.md:{block.line}: {command}: exit {proc.returncode}"
            assert proc.returncode == expected_exit(command), f"{where}\n{output}"
            assert "Traceback" not in proc.stderr, command
