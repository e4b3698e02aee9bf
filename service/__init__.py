"""simguard.service: training, replay memory, storage, restore engine, daemon and API.

`from service import Run, RunConfig` is the Python API. Names are resolved lazily so that
`simguard scan` does not import torch.
"""

from __future__ import annotations

from typing import Any

__all__ = ["Run", "RunConfig"]


def __getattr__(name: str) -> Any:
    if name == "Run":
        from service.run import Run

        return Run
    if name == "RunConfig":
        from service.config import RunConfig

        return RunConfig
    raise AttributeError(f"module 'service' has no attribute {name!r}")
