"""Fixtures: the real app (daemon included) under TestClient on a temporary data directory."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

sys.path.insert(0, str(Path(__file__).parent))

from service.api.app import create_app
from service.settings import Settings


@pytest.fixture
def make_client(tmp_path: Path) -> Iterator[Callable[..., TestClient]]:
    clients: list[TestClient] = []

    def make(**overrides: Any) -> TestClient:
        base: dict[str, Any] = dict(data_dir=tmp_path / "data", default_run_env=None,
                                    max_concurrent_runs=2, status_interval_s=0.2,
                                    memory_budget_bytes=1 << 30)
        base.update(overrides)
        client = TestClient(create_app(Settings(**base)))
        client.__enter__()
        clients.append(client)
        return client

    yield make
    for c in clients:
        c.__exit__(None, None, None)
