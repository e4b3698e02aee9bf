"""Daemon settings: flags, SIMGUARD_* environment variables or a settings file (YAML or JSON),
built once at start-up."""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from service.errors import InvalidValue
from service.logs import LogFormat
from service.storage.location import StoreLocation
from service.torch_threads import DEFAULT_TORCH_THREADS, usable_cpus


def package_scenes_dir() -> Path | None:
    """The installed `scenes` package's directory (found, not imported)."""
    spec = importlib.util.find_spec("scenes")
    locations = spec.submodule_search_locations if spec is not None else None
    return Path(next(iter(locations))) if locations else None


def _half_of_memory() -> int:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2
    except (ValueError, OSError):
        return 4 << 30


class Settings(BaseSettings):
    """Everything the daemon and its API are configured by. Passed down; never a global."""

    model_config = SettingsConfigDict(env_prefix="SIMGUARD_", frozen=True, extra="forbid")

    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=0, le=65535)
    data_dir: Path = Path("simguard-data")
    # postgresql://...: the cluster store (rows and blobs in PostgreSQL, the `cluster` extra);
    # None: the embedded store (SQLite and files in data_dir)
    database: str | None = None
    # where runs train: "local" (a worker process per run on this machine) or "ray" (a Ray
    # actor per run on the cluster at ray_address; the `cluster` extra)
    executor: Literal["local", "ray"] = "local"
    ray_address: str | None = None  # host:port of the cluster's head (the GCS), or "auto"
    ray_num_cpus: float = Field(default=1.0, gt=0.0)  # CPUs each run's actor reserves
    max_concurrent_runs: int = Field(default_factory=usable_cpus, ge=1)
    # Replay memories and networks of the runs that train at once must fit into this.
    memory_budget_bytes: int = Field(default_factory=_half_of_memory, ge=1 << 20)
    max_runs: int = Field(default=500, ge=1)
    api_token: SecretStr | None = None
    auth_reads: bool = False  # reads need the token too
    resume_on_start: bool = True
    # The run created when the data directory holds none ("" or none: no default run).
    # ThinWall-v0 with the guard on: violations and restores show on the dashboard at once.
    default_run_env: str | None = "simguard/ThinWall-v0"
    default_run_frames: int | None = Field(default=200_000, ge=1)
    max_body_bytes: int = Field(default=64 << 10, ge=1024)
    # torch threads of each worker; None: automatic (service/torch_threads.py): two for SAC's and
    # TD3's native update while the runs training leave a worker two cores, otherwise one
    torch_threads: int | None = Field(default=None, ge=1)
    # env_kwargs values that name files must lie in here (the API refuses others); None: no
    # files at all. Default: the package's own scenes (service/env_files.py).
    scenes_dir: Path | None = Field(default_factory=package_scenes_dir)
    # listen beyond loopback without api_token (refused otherwise: service/exposure.py)
    insecure: bool = False
    status_interval_s: float = Field(default=0.5, gt=0.0, le=10.0)
    stop_timeout_s: float = Field(default=30.0, gt=0.0)
    log_level: Literal["critical", "error", "warning", "info", "debug"] = "info"
    log_format: LogFormat = "text"  # json: one JSON object a line
    # how often a worker logs a summary of the violations and restores since its last one
    log_summary_interval_s: float = Field(default=10.0, gt=0.0)

    @property
    def fixed_torch_threads(self) -> int:
        """The thread count where no worker chooses one: run creation, offline restores and
        audits in the daemon (the setting, or one when it is automatic)."""
        return self.torch_threads or DEFAULT_TORCH_THREADS

    @field_validator("api_token", "ray_address", mode="before")
    @classmethod
    def _empty_is_none(cls, v: object) -> object:
        return None if v == "" else v

    @field_validator("torch_threads", mode="before")
    @classmethod
    def _auto_is_none(cls, v: object) -> object:
        # SIMGUARD_TORCH_THREADS=auto (or empty) asks for the automatic count
        return None if isinstance(v, str) and v.strip().lower() in ("", "auto") else v

    @field_validator("log_level", "log_format", "executor", mode="before")
    @classmethod
    def _lower(cls, v: object) -> object:
        return v.lower() if isinstance(v, str) else v

    @field_validator("scenes_dir", mode="before")
    @classmethod
    def _empty_scenes_is_none(cls, v: object) -> object:
        return None if v in ("", "none") else v

    @field_validator("database", mode="before")
    @classmethod
    def _postgres_url(cls, v: object) -> object:
        if v in ("", None):
            return None
        if not isinstance(v, str) or not v.startswith(("postgresql://", "postgres://")):
            from service.storage.postgres import redact

            # the message names the URL without its password (it reaches logs and terminals)
            raise InvalidValue("database", redact(v) if isinstance(v, str) else v,
                               "must be a postgresql:// URL (or empty for the embedded store)")
        return v


    @model_validator(mode="after")
    def _ray_needs_an_address(self) -> Settings:
        if self.executor == "ray" and self.ray_address is None:
            raise ValueError("ray_address=None: executor='ray' needs the cluster's address "
                             "(--ray-address HOST:PORT of its head, or 'auto' for a cluster "
                             "started on this machine with `ray start`)")
        return self

    @field_validator("default_run_env", mode="before")
    @classmethod
    def _empty_env_is_none(cls, v: object) -> object:
        return None if v in ("", "none") else v

    @classmethod
    def build(cls, flags: dict[str, Any], config_file: Path | None = None) -> Settings:
        """Flags win over SIMGUARD_* variables, which win over the config file (YAML or JSON
        of these fields), which wins over the defaults."""
        given = {k: v for k, v in flags.items() if v is not None}
        if config_file is None:
            return cls(**given)
        env = cls(**given)  # its fields_set: the flags' and the environment's
        by_env = {k: getattr(env, k) for k in env.model_fields_set - set(given)}
        return cls(**{**read_settings_file(config_file), **by_env, **given})

    @property
    def store(self) -> StoreLocation:
        """Where the runs' rows and blobs live."""
        return StoreLocation(Path(self.data_dir), self.database)

    @property
    def token(self) -> str | None:
        return None if self.api_token is None else self.api_token.get_secret_value()


def read_settings_file(path: Path) -> dict[str, Any]:
    """A settings file's mapping (service/config_file.py; dashed keys as flags spell them);
    unknown keys are refused when the settings are built, naming the key."""
    from service.config_file import read_mapping

    data = read_mapping(path, "the daemon's settings")
    return {str(k).replace("-", "_"): v for k, v in data.items()}
