"""The API takes any learner: a SAC run with prioritized replay is created, trains in its
worker, and reports its algo and options in its config; a learner the action space cannot
have is refused naming the field."""

from __future__ import annotations

from api_support import tiny_run, wait_for


def test_a_sac_run_with_per_trains_through_the_api(make_client) -> None:
    c = make_client(max_concurrent_runs=1)
    created = c.post("/api/v1/runs", json=tiny_run(algo="sac", prioritized=True,
                                                   total_frames=300))
    assert created.status_code == 201, created.text
    run = created.json()
    assert (run["config"]["algo"], run["config"]["prioritized"]) == ("sac", True)
    wait_for(lambda: c.get(f"/api/v1/runs/{run['id']}").json()["state"] == "finished")
    done = c.get(f"/api/v1/runs/{run['id']}").json()
    assert done["frame"] == 300 and done["updates"] > 0


def test_noisy_sac_is_refused_naming_the_field(make_client) -> None:
    c = make_client()
    r = c.post("/api/v1/runs", json=tiny_run(algo="sac", noisy=True))
    assert r.status_code == 422 and "noisy" in r.text
