"""GuardRecords as plain arrays, so that the records a checkpoint has not seen checked yet can
be stored in it (safetensors, no pickle: a checkpoint file never runs code when read)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from detectors import GuardRecord, Snapshot
from service.errors import CorruptFile

Arrays = dict[str, NDArray[Any]]


def pack(records: Sequence[tuple[int, GuardRecord]], obs_size: int, action_size: int
         ) -> Arrays:
    """(tag, record) pairs -> arrays; `tag` is the run's frame of the record."""
    n = len(records)
    snaps = [r.snapshot for _, r in records]
    size = snaps[0].flat.size if n else 0
    counts = np.array([s.contact_depth.size for s in snaps], np.int64)
    out: Arrays = {
        "tag": np.array([t for t, _ in records], np.int64),
        "frame": np.array([s.frame for s in snaps], np.int64),
        "time": np.array([s.time for s in snaps], np.float64),
        "energy": np.array([s.energy for s in snaps], np.float64),
        "flat": np.stack([s.flat for s in snaps]) if n else np.zeros((0, size)),
        "layout": np.array(snaps[0].layout if n else (), np.int64),
        "max_depth": np.array([s.max_depth for s in snaps], np.float64),
        "contacts": counts,
        "contact_depth": (np.concatenate([s.contact_depth for s in snaps]) if n
                          else np.zeros(0)),
        "contact_geom": (np.concatenate([s.contact_geom for s in snaps]).astype(np.int32)
                         if n else np.zeros((0, 2), np.int32)),
        "contact_exclude": (np.concatenate([s.contact_exclude for s in snaps]).astype(np.int32)
                            if n else np.zeros(0, np.int32)),
        "warnings": np.array([np.frombuffer(s.warnings, np.int32) for s in snaps], np.int32)
        if n else np.zeros((0, 0), np.int32),
        "after_reset": np.array([s.after_reset for s in snaps], np.bool_),
        "is_reset": np.array([r.action is None for _, r in records], np.bool_),
        "action": np.array([_action_row(r.action, action_size) for _, r in records],
                           np.float64).reshape(n, action_size),
        "observation": np.array([_row(r.observation, obs_size) for _, r in records],
                                np.float64).reshape(n, obs_size),
        "reward": np.array([np.nan if r.reward is None else r.reward for _, r in records],
                           np.float64),
    }
    return {k: np.ascontiguousarray(v) for k, v in out.items()}


def _row(values: Any, size: int) -> NDArray[np.float64]:
    row = np.asarray(values, np.float64).reshape(-1)
    if row.size != size:
        raise ValueError(f"observation has {row.size} values, the env's space {size}")
    return row


def _action_row(action: Any, size: int) -> NDArray[np.float64]:
    if action is None:
        return np.zeros(size)
    return _row(action, size)


def unpack(arrays: Arrays, discrete: bool, where: str) -> list[tuple[int, GuardRecord]]:
    """The inverse of `pack`; `discrete`: actions were ints (a Discrete action space)."""
    try:
        starts = np.concatenate([[0], np.cumsum(arrays["contacts"])])
        layout = tuple(int(x) for x in arrays["layout"])
        out = []
        for i in range(arrays["tag"].size):
            lo, hi = int(starts[i]), int(starts[i + 1])
            snapshot = Snapshot(
                frame=int(arrays["frame"][i]), time=float(arrays["time"][i]),
                energy=float(arrays["energy"][i]), flat=arrays["flat"][i].copy(),
                layout=layout, max_depth=float(arrays["max_depth"][i]),
                contact_depth=arrays["contact_depth"][lo:hi].copy(),
                contact_geom=arrays["contact_geom"][lo:hi].copy(),
                contact_exclude=arrays["contact_exclude"][lo:hi].copy(),
                warnings=arrays["warnings"][i].astype(np.int32).tobytes(),
                after_reset=bool(arrays["after_reset"][i]))
            obs = arrays["observation"][i].copy()
            if arrays["is_reset"][i]:
                out.append((int(arrays["tag"][i]), GuardRecord(snapshot, None, obs, None)))
                continue
            action: Any = arrays["action"][i].copy()
            if discrete:
                action = int(action[0])
            out.append((int(arrays["tag"][i]),
                        GuardRecord(snapshot, action, obs, float(arrays["reward"][i]))))
        return out
    except (KeyError, IndexError, ValueError) as exc:
        raise CorruptFile(where, f"unchecked guard records unreadable: {exc}") from exc
