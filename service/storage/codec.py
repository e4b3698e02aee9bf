"""Byte formats of stored files. Both are safetensors (tensors + a JSON header: loading one
cannot execute code, unlike pickle). Blocks are additionally zlib-compressed."""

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


def encode_block(arrays: Arrays) -> bytes:
    return zlib.compress(safetensors.numpy.save(arrays), level=1)


def decode_block(data: bytes, name: str) -> Arrays:
    try:
        return safetensors.numpy.load(zlib.decompress(data))
    except Exception as exc:  # zlib and safetensors raise several types; all mean corrupt
        raise CorruptFile(name, f"not a valid block: {exc}") from exc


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
