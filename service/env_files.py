"""Which `env_kwargs` values may name files. They go to gymnasium.make, so a MuJoCo env's
`xml_file` (or any value an env opens) would have the daemon read whatever path an API caller
names. A value that looks like a path must resolve (symlinks and `..` followed) to a file inside
the daemon's scenes directory, and the env gets that resolved path: what was checked is what
is opened."""

from __future__ import annotations

import os
from pathlib import Path

from service.errors import InvalidValue

# keys that name files whatever their value looks like: xml_file, model_path, asset_dir, ...
FILE_KEY_WORDS = ("file", "path", "dir", "directory", "filename")
# suffixes of files an env could open (a bare "model.xml" is a file, "v1.5" is not)
FILE_SUFFIXES = frozenset((
    ".xml", ".mjcf", ".mjb", ".urdf", ".sdf", ".json", ".yaml", ".yml", ".toml", ".txt",
    ".csv", ".stl", ".obj", ".msh", ".ply", ".png", ".jpg", ".npy", ".npz", ".pkl",
    ".pickle", ".pt", ".pth", ".so", ".py"))


def names_a_file(key: str, value: object) -> bool:
    if not isinstance(value, str):
        return False
    words = key.lower().replace("-", "_").split("_")
    if words[-1] in FILE_KEY_WORDS:
        return True
    if "/" in value or "\\" in value or value.startswith(("~", ".")):
        return True
    return Path(value).suffix.lower() in FILE_SUFFIXES or os.path.lexists(value)


def confined_path(field: str, value: str, scenes_dir: Path | None) -> str:
    """`value` as an absolute, resolved path inside `scenes_dir` (a relative one is taken
    relative to it); InvalidValue naming `field` otherwise."""
    if scenes_dir is None:
        raise InvalidValue(field, value, "names a file, and this daemon takes none in "
                                         "env_kwargs (its scenes directory, "
                                         "SIMGUARD_SCENES_DIR, is not set)")
    root = scenes_dir.resolve()
    given = Path(value).expanduser()
    real = (given if given.is_absolute() else root / given).resolve()
    if not real.is_relative_to(root):
        raise InvalidValue(field, value, f"names a file outside the scenes directory {root} "
                                         "(SIMGUARD_SCENES_DIR; symlinks and '..' resolved)")
    if not real.is_file():
        raise InvalidValue(field, value, f"no such file in the scenes directory {root}")
    return str(real)


def confined_env_kwargs(env_kwargs: dict[str, str | int | float | bool],
                        scenes_dir: Path | None) -> dict[str, str | int | float | bool]:
    """env_kwargs with every value that names a file resolved inside `scenes_dir`."""
    return {key: confined_path(f"env_kwargs.{key}", value, scenes_dir)
            if isinstance(value, str) and names_a_file(key, value) else value
            for key, value in env_kwargs.items()}
