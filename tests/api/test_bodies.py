"""Request bodies against a real uvicorn on loopback (TestClient hands the app a streamed body
in one piece): an oversized chunked body's 413 names its real size, a body not sent as JSON
is a 415."""

from __future__ import annotations

import signal
import subprocess
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from api_support import free_port, start_daemon

LIMIT = 4096


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    port = free_port()
    data: Path = tmp_path_factory.mktemp("data")
    proc: subprocess.Popen[bytes] = start_daemon(
        data, port, env={"SIMGUARD_MAX_BODY_BYTES": str(LIMIT)})
    try:
        yield f"http://127.0.0.1:{port}/api/v1"
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(60)


def _chunks(n: int, size: int = 1000) -> Iterator[bytes]:
    for _ in range(n):
        yield b"x" * size


def test_a_chunked_oversized_body_is_413_with_its_real_size(base: str) -> None:
    r = httpx.post(f"{base}/runs", content=_chunks(10),
                   headers={"content-type": "application/json"}, timeout=30)
    assert r.request.headers.get("transfer-encoding") == "chunked"  # no Content-Length sent
    body = r.json()
    assert r.status_code == 413 and body["field"] == "body", body
    assert body["value"] == 10_000 and "of 10000 bytes" in body["message"], body
    assert f"limit of {LIMIT} bytes" in body["message"]


def test_an_endless_chunked_body_is_413_at_least_what_was_read(base: str) -> None:
    r = httpx.post(f"{base}/runs", content=_chunks(300),
                   headers={"content-type": "application/json"}, timeout=30)
    body = r.json()
    assert r.status_code == 413, body
    # read on up to 16 times the limit, then answered without the rest
    assert 16 * LIMIT < body["value"] < 300_000 and "more than" in body["message"], body


def test_a_declared_oversized_body_is_413_with_its_size(base: str) -> None:
    r = httpx.post(f"{base}/runs", content=b"x" * 5000,
                   headers={"content-type": "application/json"}, timeout=30)
    assert r.status_code == 413 and r.json()["value"] == 5000, r.text


@pytest.mark.parametrize("content_type", [None, "text/plain"])
def test_json_sent_without_its_content_type_is_415(base: str, content_type: str | None) -> None:
    headers = {} if content_type is None else {"content-type": content_type}
    r = httpx.post(f"{base}/runs", content=b'{"env_id": "CartPole-v1"}', headers=headers,
                   timeout=30)
    body = r.json()
    assert r.status_code == 415 and body["field"] == "content-type", body
    assert body["value"] == content_type and "application/json" in body["message"], body
