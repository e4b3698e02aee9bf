"""Byte formats of stored files. Both are safetensors (tensors + a JSON header: loading one
cannot execute code, unlike pickle). Blocks are additionally zlib-compressed.

A block's header metadata carries its format version (`format`):
- 1 (no `format` key: blocks written before versions existed): the replay fields with int64
  actions (the DQN family's indices);
- 2: the same fields, `action` int64 or float32 (SAC/TD3), the dtype named in `action`.
A block of any other version is refused naming it, rather than misread.
"""

from __future__ import annotations

import json
import struct
import zlib
from typing import Any

import numpy as np
import safetensors.numpy
import safetensors.torch
import torch

from service.errors import CorruptFile

Arrays = dict[str, np.ndarray]


BLOCK_FORMAT = 2
BLOCK_FORMATS = (1, 2)


def encode_block(arrays: Arrays) -> bytes:
    meta = {"format": str(BLOCK_FORMAT)}
    if "action" in arrays:
        meta["action"] = str(arrays["action"].dtype)
    return zlib.compress(safetensors.numpy.save(arrays, metadata=meta), level=1)


def block_format(raw: bytes) -> int:
    """The format version in a decompressed block's safetensors header (1 if none)."""
    (header_len,) = struct.unpack("<Q", raw[:8])
    meta = json.loads(raw[8 : 8 + header_len]).get("__metadata__") or {}
    return int(meta.get("format", "1"))


def decode_block(data: bytes, name: str) -> Arrays:
    try:
        raw = zlib.decompress(data)
        version = block_format(raw)
    except Exception as exc:  # zlib and safetensors raise several types; all mean corrupt
        raise CorruptFile(name, f"not a valid block: {exc}") from exc
    if version not in BLOCK_FORMATS:
        raise CorruptFile(name, f"block format version {version} is unknown (this simguard "
                                f"reads versions {', '.join(map(str, BLOCK_FORMATS))})")
    try:
        arrays = safetensors.numpy.load(raw)
    except Exception as exc:
        raise CorruptFile(name, f"not a valid block: {exc}") from exc
    if version == 1 and "action" in arrays and arrays["action"].dtype != np.int64:
        raise CorruptFile(name, f"a version 1 block holds int64 actions, not "
                                f"{arrays['action'].dtype}")
    return arrays


def encode_tensors(tensors: dict[str, torch.Tensor], meta: dict[str, Any]) -> bytes:
    contiguous = {k: v.contiguous() for k, v in tensors.items()}
    return safetensors.torch.save(contiguous, metadata={"simguard": json.dumps(meta)})


def decode_tensors(data: bytes, name: str) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    try:
        (header_len,) = struct.unpack("<Q", data[:8])
        header = json.loads(data[8 : 8 + header_len])
        meta = json.loads(header.get("__metadata__", {}).get("simguard", "{}"))
        return safetensors.torch.load(data), meta
    except Exception as exc:  # any parse failure means the file is not what we wrote
        raise CorruptFile(name, f"not a valid tensor file: {exc}") from exc
