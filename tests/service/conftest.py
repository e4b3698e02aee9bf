"""Shared fixtures: small real runs (CartPole, real torch, real SQLite) on a temporary dir."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import torch
from service_support import small_config

from service import Run


@pytest.fixture(autouse=True, scope="session")
def _one_torch_thread() -> None:
    # Tiny networks on 2 shared cores: intra-op threads only add contention.
    torch.set_num_threads(1)


@pytest.fixture
def make_run(tmp_path: Path) -> Iterator[Callable[..., Run]]:
    runs: list[Run] = []

    def make(**overrides: Any) -> Run:
        run = Run.create(small_config(**overrides), tmp_path / "data")
        runs.append(run)
        return run

    yield make
    for run in runs:
        run.close()  # idempotent: a test may have closed it already
