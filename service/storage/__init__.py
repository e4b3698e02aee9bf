"""Storage: a run's rows and blobs in the embedded store (SQLite WAL plus crash-safe
safetensors files, one directory per run) or the cluster store (PostgreSQL); the rest of the
service reaches either through this package alone (service/storage/location.py says which).

Storage, Commit and Drop are resolved on first use: the store imports torch, and readers of
the rows alone (the API's views, `simguard runs`) must not pay for it."""

from __future__ import annotations

from typing import Any

from service.storage.db import BlockRow, CheckpointRow, WeightsRow

__all__ = ["BlockRow", "CheckpointRow", "Commit", "Drop", "Storage", "WeightsRow"]


def __getattr__(name: str) -> Any:
    if name in ("Commit", "Drop", "Storage"):
        from service.storage import store

        return getattr(store, name)
    raise AttributeError(f"module 'service.storage' has no attribute {name!r}")
