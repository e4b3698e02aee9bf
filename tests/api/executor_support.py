"""The executors the executor suite runs against: local processes always, and the Ray cluster
SIMGUARD_TEST_RAY names (`.ci/ray.sh start DIR` starts one of two nodes on loopback; clients
then need RAY_AUTH_TOKEN_PATH=DIR/token). Without ray installed, or without that variable, the
Ray cases skip, saying which. Nothing here imports ray."""

from __future__ import annotations

import importlib.util
import os
from typing import Any

import pytest

ENV = "SIMGUARD_TEST_RAY"


def ray_address() -> str:
    """The test cluster's address, or a skip naming what is missing (a failure where
    SIMGUARD_TEST_RAY_REQUIRED=1 says the cluster must be there: .ci/run's Ray step)."""
    missing = None
    if importlib.util.find_spec("ray") is None:
        missing = "ray is not installed (the cluster extra: pip install 'simguard[cluster]')"
    elif not os.environ.get(ENV):
        missing = (f"no Ray cluster: set {ENV}=HOST:PORT of its head "
                   f"(bash .ci/ray.sh start DIR prints one)")
    if missing is None:
        return os.environ[ENV]
    if os.environ.get(f"{ENV}_REQUIRED") == "1":
        pytest.fail(missing)
    pytest.skip(missing)


def executor_settings(name: str) -> dict[str, Any]:
    """The daemon settings that select executor `name` (skips for an unavailable Ray)."""
    if name == "local":
        return {}
    return {"executor": "ray", "ray_address": ray_address()}


EXECUTORS = ["local", pytest.param("ray", marks=pytest.mark.ray)]
