"""The row records of a run's storage, and the embedded store's file name."""

from __future__ import annotations

from dataclasses import dataclass

DB_NAME = "simguard.db"


@dataclass(frozen=True)
class FileRow:
    """A blob as its row names it: the relative path, its SHA-256 and its size."""

    path: str
    sha256: str
    bytes: int


@dataclass(frozen=True)
class CheckpointRow:
    """A checkpoint at `frame`; the replay memory then held seq [added - size, added)."""

    frame: int
    added: int
    size: int
    digest: str
    file: FileRow
    reason: str

    @property
    def start(self) -> int:
        return self.added - self.size


@dataclass(frozen=True)
class BlockRow:
    idx: int
    seq_lo: int
    seq_hi: int
    frame_lo: int
    frame_hi: int
    file: FileRow


@dataclass(frozen=True)
class WeightsRow:
    """W_idx: policy weights taken as block idx began to be evicted (W_0: initial weights)."""

    idx: int
    file: FileRow
