"""Over the API a run chooses its guard inline (never by a path the server would read), and the
run's view shows the guard in use, the same after the daemon restarts."""

from __future__ import annotations

from typing import Any

import pytest
from api_support import tiny_run

from detectors import DETECTOR_ORDER

RUNS = "/api/v1/runs"


def _error(r: Any, field: str) -> dict[str, Any]:
    assert r.status_code == 422, r.text
    body = r.json()
    assert body["field"] == field, body
    return body


@pytest.fixture
def client(make_client):
    return make_client()


@pytest.mark.parametrize("path", ["/etc/passwd", "profiles/mine.json", ""])
def test_a_profile_path_is_refused(client, path: str) -> None:
    body = _error(client.post(RUNS, json=tiny_run(guard_profile=path)), "guard_profile")
    assert body["value"] == path and "inline" in body["message"]


@pytest.mark.parametrize(("profile", "field", "value"), [
    ({"no_such_threshold": 2.0}, "guard_profile.no_such_threshold", 2.0),
    ({"energy_tol_j": -1.0}, "guard_profile.energy_tol_j", -1.0),
    ({"huge": True}, "guard_profile.huge", True),
])
def test_a_bad_inline_profile_names_field_and_value(client, profile, field, value) -> None:
    body = _error(client.post(RUNS, json=tiny_run(guard_profile=profile)), field)
    assert body["value"] == value and field in body["message"]


@pytest.mark.parametrize(("patch", "field", "value"), [
    ({"guard_detectors": ["energy", "friction"]}, "guard_detectors", "friction"),
    ({"guard_detectors": []}, "guard_detectors", []),
    ({"guard_detectors": "energy"}, "guard_detectors", "energy"),
    ({"calibrate_steps": 3}, "calibrate_steps", 3),
    ({"calibrate_steps": 50, "guard_profile": {"energy_tol_j": 1.0}}, "calibrate_steps", 50),
    ({"guard": False, "guard_detectors": ["energy"]}, "guard_detectors", ["energy"]),
    ({"env_id": "CartPole-v1", "guard_profile": {"energy_tol_j": 1.0}}, "guard_profile", None),
])
def test_bad_guard_choices_are_422_naming_the_field(client, patch, field, value) -> None:
    body = _error(client.post(RUNS, json=tiny_run(**patch)), field)
    if value is not None:
        assert body["value"] == value


def test_the_view_shows_the_guard_in_use_across_a_restart(make_client) -> None:
    client = make_client(max_concurrent_runs=1)  # one worker to spawn and stop: fast
    made = {
        "default": client.post(RUNS, json=tiny_run()).json(),
        "inline": client.post(RUNS, json=tiny_run(
            guard_profile={"energy_tol_j": 0.25}, guard_detectors=["energy", "instability"],
        )).json(),
        "calibrated": client.post(RUNS, json=tiny_run(calibrate_steps=60)).json(),
        "off": client.post(RUNS, json=tiny_run(guard=False)).json(),
    }
    assert made["default"]["guard"]["source"] == "shipped"  # InvertedPendulum-v5's own
    assert made["default"]["guard"]["detectors"] == list(DETECTOR_ORDER)
    inline = made["inline"]["guard"]
    assert inline["source"] == "inline" and inline["profile"]["energy_tol_j"] == 0.25
    assert inline["detectors"] == ["instability", "energy"]
    calibrated = made["calibrated"]["guard"]
    assert calibrated["source"] == "calibrated"
    assert calibrated["profile"]["calibration"]["steps"] == 60
    assert made["off"]["guard"] is None
    client.__exit__(None, None, None)  # the daemon stops: its runs checkpoint

    again = make_client(resume_on_start=False)  # a new daemon on the same data directory
    for run in made.values():
        view = again.get(f"{RUNS}/{run['id']}").json()
        assert view["guard"] == run["guard"] and view["config"] == run["config"]
