"""Shared fixtures: small real runs (CartPole, real torch, real SQLite) on a temporary dir, and
the stores of the storage contract (`store`: the embedded one and, with a server, PostgreSQL)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import torch
from service_support import small_config
from store_support import STORE_KINDS, forget_store, new_store

from service import Run
from service.storage.location import StoreLocation


@pytest.fixture(autouse=True, scope="session")
def _one_torch_thread() -> None:
    # Tiny networks on 2 shared cores: intra-op threads only add contention.
    torch.set_num_threads(1)


@pytest.fixture
def restore_torch_threads() -> Iterator[None]:
    """For a test that changes the process-wide torch thread count."""
    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)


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


@pytest.fixture(params=STORE_KINDS)
def store(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[StoreLocation]:
    """Each store of the contract, empty (PostgreSQL: a fresh database)."""
    where = new_store(request.param, tmp_path / "data")
    yield where
    forget_store(where)


@pytest.fixture
def make_stored_run(store: StoreLocation) -> Iterator[Callable[..., Run]]:
    """`make_run` on each store of the contract."""
    runs: list[Run] = []

    def make(**overrides: Any) -> Run:
        run = Run.create(small_config(**overrides), store)
        runs.append(run)
        return run

    yield make
    for run in runs:
        run.close()
