"""Every swarmpose session sends in batches of ``zconfig.TX_BATCH_BYTES`` unless its ``--config`` file
chooses a size itself (docs/runtime.md, "Reliability: soak under chaos")."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest
import zenoh

from swarmpose.runtime import zconfig

ENDPOINT = "tcp/127.0.0.1:7447"


def _batch(conf: zenoh.Config) -> int:
    return int(json.loads(conf.get_json(zconfig.BATCH)))


@pytest.mark.parametrize("make", [lambda f: zconfig.client_config([ENDPOINT], config_file=f),
                                  lambda f: zconfig.router_config([ENDPOINT], config_file=f)],
                         ids=["client", "router"])
def test_batch_size_is_swarmposes_unless_the_file_sets_one(make: Callable[[str | None], zenoh.Config],
                                                            tmp_path: Path) -> None:
    assert zconfig.TX_BATCH_BYTES < zconfig.ZENOH_BATCH_BYTES
    assert _batch(make(None)) == zconfig.TX_BATCH_BYTES
    unrelated = tmp_path / "lease.json5"
    unrelated.write_text('{ transport: { link: { tx: { keep_alive: 4 } } } }')
    assert _batch(make(str(unrelated))) == zconfig.TX_BATCH_BYTES
    own = tmp_path / "batch.json5"
    own.write_text('{ transport: { link: { tx: { batch_size: 32768 } } } }')
    assert _batch(make(str(own))) == 32768
