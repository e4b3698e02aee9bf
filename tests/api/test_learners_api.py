"""The API takes any learner: a SAC run with prioritized replay is created, trains in its
worker, and reports its algo and options in its config; a learner the action space cannot
have is refused naming the field."""

from __future__ import annotations

import pytest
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


def test_an_automatic_thread_count_shares_the_cores(make_client) -> None:
    """torch_threads unset: a worker's native SAC update takes its share of the cores (two
    while it trains alone on two or more), the DQN family one, and a second run starting or
    stopping moves the share (its bits do not follow the count: tests/service/
    test_native_update.py)."""
    from service.learner import native
    from service.torch_threads import thread_budget, usable_cpus

    if not native.same_bits_on_any_count():
        pytest.skip("no native update with the same bits on any thread count here")
    alone, shared = thread_budget(usable_cpus(), 1), thread_budget(usable_cpus(), 2)
    c = make_client(max_concurrent_runs=2)

    def live(run_id: str) -> dict:
        return c.get(f"/api/v1/runs/{run_id}").json()

    dqn = c.post("/api/v1/runs", json=tiny_run(algo="dqn")).json()["id"]
    wait_for(lambda: live(dqn)["updates"])
    assert live(dqn)["torch_threads"] == 1  # alone, but its small networks are fastest on one
    sac = c.post("/api/v1/runs", json=tiny_run(algo="sac")).json()["id"]
    wait_for(lambda: live(sac)["update_impl"] == "native" and live(sac)["torch_threads"] == shared)
    assert c.post(f"/api/v1/runs/{dqn}/stop").status_code == 200
    wait_for(lambda: live(sac)["torch_threads"] == alone)
    at = live(sac)["frame"]
    wait_for(lambda: live(sac)["frame"] > at + 200)  # it trains on with the new count


def test_a_fixed_thread_count_is_kept(make_client) -> None:
    c = make_client(max_concurrent_runs=1, torch_threads=1)
    sac = c.post("/api/v1/runs", json=tiny_run(algo="sac")).json()["id"]
    run = wait_for(lambda: ((r := c.get(f"/api/v1/runs/{sac}").json())["updates"] or 0) > 100 and r)
    assert run["torch_threads"] == 1
