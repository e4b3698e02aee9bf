"""Crash-safe files: a file is either absent or complete. Written to a temporary name, fsynced,
renamed into place and the directory fsynced; read back only against its recorded SHA-256."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from service.errors import CorruptFile

TMP_SUFFIX = ".tmp"


def fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: Path, data: bytes, sync_dir: bool = True) -> str:
    """Write data to path atomically and durably; returns its SHA-256 hex. With
    `sync_dir=False` the caller fsyncs the directory (once for many files) before relying on
    the rename being durable."""
    tmp = path.with_name(path.name + TMP_SUFFIX)
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    if sync_dir:
        fsync_dir(path.parent)
    return hashlib.sha256(data).hexdigest()


def read_verified(path: Path, sha256: str, size: int) -> bytes:
    """The file's bytes, or CorruptFile naming it when missing, truncated or altered."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise CorruptFile(path, "missing") from None
    if len(data) != size:
        raise CorruptFile(path, f"truncated or resized: {len(data)} bytes, expected {size}")
    if hashlib.sha256(data).hexdigest() != sha256:
        raise CorruptFile(path, "contents do not match the recorded SHA-256")
    return data


def unlink_quietly(paths: list[Path]) -> None:
    """Remove files already dropped from the database; a missing one is already gone."""
    for p in paths:
        p.unlink(missing_ok=True)
