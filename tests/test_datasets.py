"""The benchmark files shipped in ``tests/data`` are the published ones: every size and sha256 of
its README table, the copies in ``../shared/datasets`` (when present) byte for byte the same."""

from __future__ import annotations

import hashlib
import re

import pytest

from tests.conftest import DATASETS_DIR, SHIPPED_DIR

ROW = re.compile(r"^\| (\S+\.g2o) \| [23] \| \d+ \| \d+ \| (\d+) \| ([0-9a-f]{64}) \|", re.MULTILINE)


def shipped_table() -> dict[str, tuple[int, str]]:
    """``{file: (size, sha256)}`` from tests/data/README.md."""
    return {name: (int(size), digest) for name, size, digest in ROW.findall((SHIPPED_DIR / "README.md").read_text())}


def test_the_table_lists_exactly_the_shipped_files() -> None:
    assert sorted(shipped_table()) == sorted(p.name for p in SHIPPED_DIR.glob("*.g2o"))
    assert len(shipped_table()) == 4


@pytest.mark.parametrize("name", sorted(shipped_table()))
def test_every_shipped_file_has_its_published_size_and_checksum(name: str) -> None:
    size, digest = shipped_table()[name]
    data = (SHIPPED_DIR / name).read_bytes()
    assert len(data) == size and hashlib.sha256(data).hexdigest() == digest


@pytest.mark.datasets
@pytest.mark.parametrize("name", sorted(shipped_table()))
def test_the_shared_copy_is_the_same_file(name: str) -> None:
    shared = DATASETS_DIR / name
    if not shared.is_file():
        pytest.skip(f"{shared} is absent (../shared sits next to the repository)")
    assert shared.read_bytes() == (SHIPPED_DIR / name).read_bytes()
