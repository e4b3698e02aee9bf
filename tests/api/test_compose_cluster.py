"""docker/compose.yaml's cluster profile (no engine runs here): PostgreSQL, a Ray head, Ray
workers and the daemon agree on addresses and credentials, the daemon's environment builds
settings that select the Ray executor and the cluster store, and the image has the extra they
need. The same command (`simguard serve` with SIMGUARD_EXECUTOR and SIMGUARD_RAY_ADDRESS) runs
against a real cluster in test_executors.py."""

from __future__ import annotations

import re
import tomllib
from typing import Any
from urllib.parse import urlsplit

import yaml
from api_support import ROOT

from service.settings import Settings

CLUSTER = ("postgres", "ray-head", "ray-worker", "simguard-cluster")


def _compose() -> dict[str, Any]:
    return yaml.safe_load((ROOT / "docker" / "compose.yaml").read_text())


def _filled(value: object) -> str:
    """A compose value with its ${VAR:-default} taken from an empty environment."""
    return re.sub(r"\$\{[A-Z_]+:-([^}]*)\}", r"\1", str(value))


def _flag(argv: list[str], name: str) -> str:
    return _filled(argv[argv.index(name) + 1])


def test_the_cluster_profile_has_its_four_services_and_leaves_the_default_alone() -> None:
    services = _compose()["services"]
    assert "profiles" not in services["simguard"]  # `docker compose up` as before
    for name in CLUSTER:
        assert services[name]["profiles"] == ["cluster"], name
    assert services["ray-head"]["build"]["args"]["EXTRAS"] == "cluster"
    assert {services[n]["image"] for n in CLUSTER[1:]} == {"simguard:cluster"}
    extra = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]["cluster"]
    assert any(d.startswith("ray") for d in extra) and any(d.startswith("psycopg") for d in extra)
    assert 'pip install ".${EXTRAS:+[$EXTRAS]}"' in (ROOT / "docker" / "Dockerfile").read_text()


def test_the_daemon_reaches_the_head_and_the_database_the_profile_starts() -> None:
    services = _compose()["services"]
    head = services["ray-head"]["command"]
    head_address = f"ray-head:{_flag(head, '--port')}"
    assert "--head" in head and _flag(head, "--num-cpus") == "0"
    assert _flag(services["ray-worker"]["command"], "--address") == head_address

    daemon = services["simguard-cluster"]
    env = {k: _filled(v) for k, v in daemon["environment"].items()}
    settings = Settings(**{k.removeprefix("SIMGUARD_").lower(): v for k, v in env.items()
                           if k.startswith("SIMGUARD_")})
    assert settings.executor == "ray" and settings.ray_address == head_address
    url = urlsplit(settings.database or "")
    pg = {k: _filled(v) for k, v in services["postgres"]["environment"].items()}
    assert (url.hostname, url.port, url.username, url.password, url.path) == (
        "postgres", 5432, pg["POSTGRES_USER"], pg["POSTGRES_PASSWORD"], f"/{pg['POSTGRES_DB']}")
    # every node and the daemon carry the same Ray token
    tokens = {services[n]["environment"]["RAY_AUTH_TOKEN"] for n in CLUSTER[1:]}
    assert tokens == {"${RAY_AUTH_TOKEN:-}"}

    argv = daemon["command"]
    assert argv[:2] == ["sh", "-c"]
    script = argv[2].replace("$$", "$")  # compose's escape for a literal $
    join, _, serve = script.partition(" && ")
    assert join.startswith('ray start --address "$SIMGUARD_RAY_ADDRESS"') and \
        "--num-cpus 0" in join
    assert serve == "exec simguard serve"  # exec: SIGTERM reaches the daemon itself
    assert set(daemon["depends_on"]) == {"postgres", "ray-head"}
    assert daemon["ports"] == ["127.0.0.1:8001:8000"]
