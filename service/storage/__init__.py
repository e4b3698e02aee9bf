"""Storage: SQLite (WAL) rows plus crash-safe safetensors files, one directory per run."""

from service.storage.db import BlockRow, CheckpointRow, WeightsRow
from service.storage.store import Commit, Drop, Storage

__all__ = ["BlockRow", "CheckpointRow", "Commit", "Drop", "Storage", "WeightsRow"]
