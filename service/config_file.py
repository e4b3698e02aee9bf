"""A config file: a mapping as JSON (by its `.json` suffix) or YAML, read for a run
(`simguard train --config`) or for the daemon (`simguard serve --config`); errors name the
file as `config` and say what is wrong, with the line for YAML."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from service.errors import InvalidValue


def read_mapping(path: Path, holds: str) -> dict[str, Any]:
    """The file's mapping (an empty file: {}); `holds` names what it should hold, for the
    error when it holds something else."""
    import yaml  # only the commands that read a file pay for it

    try:
        text = path.read_text()
    except OSError as exc:
        raise InvalidValue("config", str(path), f"cannot be read: {exc.strerror}") from None
    try:
        data = json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
    except json.JSONDecodeError as exc:
        raise InvalidValue("config", str(path), f"not JSON: {exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark is not None else ""
        problem = getattr(exc, "problem", None) or "cannot be parsed"
        raise InvalidValue("config", str(path), f"not YAML: {where}{problem}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise InvalidValue("config", str(path),
                           f"must hold {holds} as a mapping, not {type(data).__name__}")
    return data
