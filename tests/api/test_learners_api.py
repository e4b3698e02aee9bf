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


def test_a_live_run_says_which_update_it_runs(make_client) -> None:
    from service.learner import native

    built = not isinstance(native.load(), str)  # as the worker will find it (the same cache)
    c = make_client(max_concurrent_runs=3)
    ids = {name: c.post("/api/v1/runs", json=tiny_run(**body)).json()["id"] for name, body in {
        "sac": dict(algo="sac"), "dqn": dict(algo="dqn"),
        "waiting": dict(algo="td3", learning_starts=10**6)}.items()}

    def live(name: str, check: str) -> dict:
        return wait_for(lambda: (r := c.get(f"/api/v1/runs/{ids[name]}").json())[check] and r)

    sac = live("sac", "updates")
    assert sac["update_impl"] == ("native" if built else "python")
    assert (sac["update_impl_reason"] is None) == built
    dqn = live("dqn", "updates")
    assert (dqn["update_impl"], dqn["update_impl_reason"]) == ("python", None)
    waiting = live("waiting", "frame")
    assert (waiting["update_impl"], waiting["updates"]) == ("pending", 0)
    for run_id in ids.values():
        c.post(f"/api/v1/runs/{run_id}/stop")
    stopped = c.get(f"/api/v1/runs/{ids['sac']}").json()  # its worker's last report
    assert (stopped["state"], stopped["update_impl"]) == ("stopped", sac["update_impl"])
