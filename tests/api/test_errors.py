"""Every error of the API, against the real app: JSON bodies that name the field and value."""

from __future__ import annotations

import pytest
from api_support import tiny_run
from fastapi.testclient import TestClient

from detectors import DETECTOR_ORDER

RUNS = "/api/v1/runs"


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory):
    from service.api.app import create_app
    from service.settings import Settings

    settings = Settings(data_dir=tmp_path_factory.mktemp("data"), default_run_env=None,
                        max_concurrent_runs=1, memory_budget_bytes=64 << 20,
                        max_body_bytes=4096)
    with TestClient(create_app(settings)) as c:
        yield c


@pytest.fixture(scope="module")
def stopped_run(client: TestClient) -> str:
    r = client.post(RUNS, json=tiny_run())
    assert r.status_code == 201, r.text
    run_id = r.json()["id"]
    r = client.post(f"{RUNS}/{run_id}/stop")
    assert r.status_code == 200 and r.json()["state"] == "stopped", r.text
    return run_id


def _error(r, status: int, field: str | None) -> dict:
    assert r.status_code == status, r.text
    body = r.json()
    assert body["status"] == status and body["field"] == field, body
    assert body["message"]
    return body


@pytest.mark.parametrize(("patch", "field", "value"), [
    ({"seed": "abc"}, "seed", "abc"),
    ({"gamma": "high"}, "gamma", "high"),
    ({"hidden_sizes": "wide"}, "hidden_sizes", "wide"),
    ({"algo": "ppo"}, "algo", "ppo"),
    ({"gamma": 1.5}, "gamma", 1.5),
    ({"batch_size": -1}, "batch_size", -1),
    ({"total_frames": 0}, "total_frames", 0),
    ({"no_such_option": 1}, "no_such_option", 1),
])
def test_wrong_types_and_ranges_are_422_naming_the_field(client, patch, field, value) -> None:
    body = _error(client.post(RUNS, json=tiny_run(**patch)), 422, field)
    assert body["value"] == value


def test_model_level_check_names_its_field(client) -> None:
    body = _error(client.post(RUNS, json=tiny_run(replay_capacity=1050)), 422,
                  "replay_capacity")
    assert body["value"] == 1050 and "block_size" in body["message"]


@pytest.mark.parametrize("env_id", ["NoSuchEnv-v0", "gymnasium.envs:Nope-v1", "a" * 200])
def test_unknown_env_id_is_422(client, env_id) -> None:
    body = _error(client.post(RUNS, json=tiny_run(env_id=env_id)), 422, "env_id")
    assert body["value"] == env_id


def test_guard_on_a_non_mujoco_env_is_422(client) -> None:
    _error(client.post(RUNS, json=tiny_run(env_id="CartPole-v1", guard=True)), 422, "guard")


def test_replay_memory_over_the_budget_is_422(client) -> None:
    # 64 MiB budget; InvertedPendulum transitions take 63 bytes: 2*10^6 of them do not fit
    body = _error(client.post(RUNS, json=tiny_run(replay_capacity=2_000_000)), 422,
                  "replay_capacity")
    assert "memory budget" in body["message"] and body["value"] == 2_000_000
    _error(client.post(RUNS, json=tiny_run(hidden_sizes=[4096, 4096])), 422, "hidden_sizes")
    _error(client.post(RUNS, json=tiny_run(batch_size=10**9)), 422, "batch_size")


def test_malformed_json_is_422(client) -> None:
    r = client.post(RUNS, content=b'{"env_id": "Hopper-v5",', headers={
        "content-type": "application/json"})
    _error(r, 422, "body")
    r = client.post(RUNS, content=b"[1, 2]", headers={"content-type": "application/json"})
    assert r.status_code == 422


def test_oversized_body_is_413(client) -> None:
    big = tiny_run(env_kwargs={"pad": "x" * 5000})
    body = _error(client.post(RUNS, json=big), 413, "body")
    assert body["value"] > 4096

    def chunks():  # no Content-Length: the limit holds for a streamed body too
        for _ in range(10):
            yield b"x" * 1000

    body = _error(client.post(RUNS, content=chunks(),
                              headers={"content-type": "application/json"}), 413, "body")
    assert body["value"] == 10_000, body  # chunks under real uvicorn: tests/api/test_bodies.py


@pytest.mark.parametrize("content_type", [None, "text/plain", "application/x-www-form-urlencoded"])
def test_a_body_not_sent_as_json_is_415_naming_the_content_type(client, content_type) -> None:
    headers = {} if content_type is None else {"content-type": content_type}
    r = client.post(RUNS, content=b'{"env_id": "CartPole-v1"}', headers=headers)
    body = _error(r, 415, "content-type")
    assert body["value"] == content_type and "application/json" in body["message"], body
    r = client.post(f"{RUNS}/nosuchrun/restore", content=b'{"frame": 0}', headers=headers)
    assert r.status_code == 415, r.text
    # a +json type is JSON; a command without a body needs no Content-Type
    ok = client.post(RUNS, content=b'{"env_id": "NoSuchEnv-v0"}',
                     headers={"content-type": "application/merge-patch+json"})
    assert ok.status_code == 422 and ok.json()["field"] == "env_id", ok.text
    assert client.post(f"{RUNS}/nosuchrun/pause").status_code == 404


def test_unknown_run_is_404(client) -> None:
    for method, path in [("get", ""), ("get", "/metrics"), ("get", "/violations"),
                         ("get", "/checkpoints"), ("get", "/restores"), ("post", "/pause"),
                         ("post", "/resume"), ("post", "/stop"), ("delete", "")]:
        body = _error(client.request(method, f"{RUNS}/nosuchrun{path}"), 404, "run_id")
        assert body["value"] == "nosuchrun"
    _error(client.post(f"{RUNS}/nosuchrun/restore", json={"frame": 0}), 404, "run_id")


def test_restore_frames_negative_future_and_wrong_types(client, stopped_run) -> None:
    url = f"{RUNS}/{stopped_run}/restore"
    assert _error(client.post(url, json={"frame": -1}), 422, "frame")["value"] == -1
    _error(client.post(url, json={"frame": "soon"}), 422, "frame")
    _error(client.post(url, json={"frame": 0, "mode": "magic"}), 422, "mode")
    body = _error(client.post(url, json={"frame": 10**9}), 409, "frame")
    assert body["value"] == 10**9 and "future" in body["message"]


def test_wrong_state_is_409(client, stopped_run) -> None:
    body = _error(client.post(f"{RUNS}/{stopped_run}/pause"), 409, "state")
    assert body["value"] == "stopped"
    _error(client.post(f"{RUNS}/{stopped_run}/stop"), 409, "state")


def test_bad_query_parameters_are_422(client, stopped_run) -> None:
    _error(client.get(f"{RUNS}/{stopped_run}/metrics?since=abc"), 422, "since")
    _error(client.get(f"{RUNS}/{stopped_run}/metrics?limit=0"), 422, "limit")
    _error(client.get(f"{RUNS}/{stopped_run}/violations?since_id=-5"), 422, "since_id")


def test_an_unknown_detector_filter_is_422_naming_the_known_ones(client, stopped_run) -> None:
    body = _error(client.get(f"{RUNS}/{stopped_run}/violations?detector=bogus"), 422,
                  "detector")
    assert body["value"] == "bogus"
    assert all(name in body["message"] for name in DETECTOR_ORDER), body
    for name in (*DETECTOR_ORDER, "non_finite"):  # every real name still filters
        r = client.get(f"{RUNS}/{stopped_run}/violations?detector={name}")
        assert r.status_code == 200 and r.json()["violations"] == [], r.text


def test_unknown_route_and_method_are_json(client) -> None:
    assert client.get("/api/v1/nothing").json()["status"] == 404
    assert client.put(RUNS).json()["status"] == 405


def test_token_needed_for_mutations_and_optionally_reads(make_client) -> None:
    c = make_client(api_token="s3cret")
    for headers in ({}, {"Authorization": "Bearer wrong"}, {"Authorization": "Basic s3cret"}):
        _error(c.post(RUNS, json=tiny_run(), headers=headers), 401, "authorization")
        assert c.post(f"{RUNS}/x/stop", headers=headers).status_code == 401
    assert c.get(RUNS).status_code == 200  # reads stay open by default
    ok = c.post(RUNS, json=tiny_run(env_id="NoSuchEnv-v0"),
                headers={"Authorization": "Bearer s3cret"})
    assert ok.status_code == 422  # past the auth check
    assert c.get("/api/v1/info").json()["auth"] is True

    c2 = make_client(api_token="s3cret", auth_reads=True, data_dir=c.app.state.settings.data_dir
                     .parent / "other")
    _error(c2.get(RUNS), 401, "authorization")
    assert c2.get("/metrics").status_code == 401
    assert c2.get(RUNS, headers={"Authorization": "Bearer s3cret"}).status_code == 200
    assert c2.get("/healthz").status_code == 200  # probes never need the token
