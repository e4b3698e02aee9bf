"""The executor suite: the same tests against local worker processes and a Ray cluster
(executor_support.py; the Ray cases skip without ray or SIMGUARD_TEST_RAY): create, pause,
resume, restore, stop, and a worker killed with SIGKILL failing only its run, which resumes
in a new worker from its newest checkpoint. Against Ray alone: a node that dies fails the run
on it, which resumes on another node; a daemon killed and restarted finds its actors again."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import httpx
import pytest
from api_support import free_port, process_gone, start_daemon, tiny_run, wait_for
from executor_support import EXECUTORS, executor_settings, ray_address

from service.daemon.registry import Registry

sys.path.insert(0, str(Path(__file__).parents[1] / "service"))
from store_support import STORE_KINDS, forget_store, new_store

RUNS = "/api/v1/runs"


def _get(c: Any, run_id: str) -> dict[str, Any]:
    r = c.get(f"{RUNS}/{run_id}")
    assert r.status_code == 200, r.text
    return r.json()


def _live(c: Any, run_id: str) -> dict[str, Any] | None:
    return c.app.state.daemon.live(run_id)


@pytest.mark.parametrize("executor", EXECUTORS)
def test_create_pause_resume_restore_stop(make_client, executor: str) -> None:
    c = make_client(max_concurrent_runs=2, **executor_settings(executor))
    assert c.app.state.daemon.executor.name == executor
    run = c.post(RUNS, json=tiny_run(seed=1)).json()["id"]
    got = wait_for(lambda: (r := _get(c, run))["frame"] >= 300 and r, timeout=120)
    assert got["state"] == "running" and got["fps"] > 0
    live = _live(c, run)
    assert live is not None and live["pid"] != os.getpid()
    assert ("node" in live) == (executor == "ray")  # an actor says where it runs
    if executor == "ray":  # the actor holds a CPU and the memory the budget check estimated
        import ray

        total, free = ray.cluster_resources(), ray.available_resources()
        assert total["CPU"] - free.get("CPU", 0.0) >= 1.0
        assert total["memory"] - free.get("memory", 0.0) >= c.app.state.daemon.record(
            run).memory_bytes > 0

    assert c.post(f"{RUNS}/{run}/pause").json()["state"] == "paused"
    held = _get(c, run)["frame"]
    time.sleep(1.0)
    assert _get(c, run)["frame"] == held and _get(c, run)["state"] == "paused"
    assert c.post(f"{RUNS}/{run}/pause").status_code == 409
    assert c.post(f"{RUNS}/{run}/resume").json()["state"] == "running"
    wait_for(lambda: _get(c, run)["frame"] > held + 100, timeout=60)

    rep = c.post(f"{RUNS}/{run}/restore", json={"frame": 250})
    assert rep.status_code == 200, rep.text
    report = rep.json()
    assert report["checkpoint_frame"] == 200 and report["frame_after"] == 200
    assert [r["id"] for r in c.get(f"{RUNS}/{run}/restores").json()["restores"]
            if r["reason"] == "manual"] == [report["id"]]
    future = c.post(f"{RUNS}/{run}/restore", json={"frame": 10**12})
    assert future.status_code == 409 and future.json()["field"] == "frame"

    stopped = c.post(f"{RUNS}/{run}/stop").json()
    assert stopped["state"] == "stopped"
    cps = c.get(f"{RUNS}/{run}/checkpoints").json()["checkpoints"]
    assert cps[-1]["frame"] == stopped["frame"]  # stop checkpointed where it stopped
    assert _live(c, run) is None
    wait_for(lambda: process_gone(live["pid"]), timeout=30)  # the worker (the actor) is ended


@pytest.mark.parametrize("executor", EXECUTORS)
def test_a_killed_worker_fails_only_its_run_which_resumes_in_a_new_one(make_client,
                                                                       executor: str) -> None:
    c = make_client(max_concurrent_runs=2, **executor_settings(executor))
    victim = c.post(RUNS, json=tiny_run(seed=3)).json()["id"]
    other = c.post(RUNS, json=tiny_run(seed=4)).json()["id"]
    for run in (victim, other):
        wait_for(lambda run=run: _get(c, run)["frame"] > 250 and _live(c, run), timeout=120)
    pid = _live(c, victim)["pid"]
    os.kill(pid, signal.SIGKILL)
    failed = wait_for(lambda: (r := _get(c, victim))["state"] == "failed" and r, timeout=60)
    assert ("SIGKILL" if executor == "local" else "run actor died") in failed["error"]
    at = _get(c, other)["frame"]
    wait_for(lambda: _get(c, other)["frame"] > at + 100, timeout=60)  # the other goes on
    assert _get(c, other)["state"] == "running"

    newest = c.get(f"{RUNS}/{victim}/checkpoints").json()["checkpoints"][-1]["frame"]
    assert c.post(f"{RUNS}/{victim}/resume").status_code == 200
    live = wait_for(lambda: (x := _live(c, victim)) and x["pid"] != pid and x, timeout=90)
    assert live["resumed_from"] == newest
    wait_for(lambda: _get(c, victim)["frame"] > newest + 50, timeout=60)
    assert _get(c, victim)["state"] == "running" and _get(c, victim)["error"] is None


def _ray_bin() -> str:
    return str(Path(sys.executable).parent / "ray")


def _alive_nodes() -> dict[str, float]:
    import ray

    return {n["NodeID"]: n["Resources"].get("CPU", 0.0) for n in ray.nodes() if n["Alive"]}


@pytest.mark.ray
def test_a_dead_node_fails_its_run_which_resumes_on_another_node(make_client) -> None:
    """The suite's cluster has two nodes of one CPU; a third joins, the third run lands on it
    (the only free CPU), and the node is killed (SIGKILL to all its processes)."""
    c = make_client(max_concurrent_runs=3, **executor_settings("ray"))
    nodes = _alive_nodes()
    assert sorted(nodes.values()) == [1.0, 1.0], f"needs two nodes of one CPU: {nodes}"
    a, b = (c.post(RUNS, json=tiny_run(seed=s)).json()["id"] for s in (5, 6))
    for run in (a, b):
        wait_for(lambda run=run: _get(c, run)["frame"] > 0 and _live(c, run), timeout=120)
    node3 = subprocess.Popen(
        [_ray_bin(), "start", "--address", ray_address(), "--node-ip-address",
         os.environ.get("SIMGUARD_TEST_RAY_EXTRA_IP", "127.0.0.4"), "--num-cpus", "1",
         "--disable-usage-stats", "--block"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        new = wait_for(lambda: set(_alive_nodes()) - set(nodes), timeout=60).pop()
        victim = c.post(RUNS, json=tiny_run(seed=7)).json()["id"]
        wait_for(lambda: _get(c, victim)["frame"] > 250, timeout=120)
        assert _live(c, victim)["node"] == new
        os.killpg(node3.pid, signal.SIGKILL)  # the machine is gone: nothing of it answers
        node3.wait(10)
        failed = wait_for(lambda: (r := _get(c, victim))["state"] == "failed" and r,
                          timeout=90)
        assert "run actor died" in failed["error"] and "node" in failed["error"]
        assert _get(c, a)["state"] == _get(c, b)["state"] == "running"

        newest = c.get(f"{RUNS}/{victim}/checkpoints").json()["checkpoints"][-1]["frame"]
        assert c.post(f"{RUNS}/{a}/stop").json()["state"] == "stopped"  # frees a node
        assert c.post(f"{RUNS}/{victim}/resume").status_code == 200
        live = wait_for(lambda: (x := _live(c, victim)) and x, timeout=90)
        assert live["node"] in nodes and live["resumed_from"] == newest
        wait_for(lambda: _get(c, victim)["frame"] > newest + 50, timeout=60)
    finally:
        if node3.poll() is None:
            os.killpg(node3.pid, signal.SIGKILL)
            node3.wait(10)


@pytest.mark.ray
@pytest.mark.parametrize("store", STORE_KINDS)
def test_a_restarted_daemon_finds_its_actors_again(tmp_path: Path, store: str) -> None:
    """SIGKILL of the daemon leaves its actors training; the next daemon lists every run,
    reattaches to the live actor (same process, frames go on), and commands reach it; the
    actor of a run marked stopped meanwhile is ended (its run then resumes: nothing holds
    it). On the cluster store too, whose runs any node reaches. The first start takes flags,
    the second the environment (as compose's cluster profile sets it)."""
    address = ray_address()
    where = new_store(store, tmp_path / "data")
    port = free_port()
    api = f"http://127.0.0.1:{port}/api/v1"
    db = ("--database", where.database) if where.database else ()
    proc = start_daemon(where.data_dir, port, "--executor", "ray", "--ray-address", address, *db)
    try:
        ids = [httpx.post(f"{api}/runs", json=tiny_run(seed=s), timeout=60).json()["id"]
               for s in (8, 9, 10)]
        assert httpx.post(f"{api}/runs/{ids[1]}/stop", timeout=60).json()["state"] in (
            "stopped", "pending")
        wait_for(lambda: httpx.get(f"{api}/runs/{ids[2]}", timeout=5).json()["frame"] > 200,
                 timeout=120)
        got = wait_for(lambda: (r := httpx.get(f"{api}/runs/{ids[0]}", timeout=5).json())
                       ["frame"] > 200 and r, timeout=120)
    finally:
        proc.kill()  # SIGKILL: the actors are detached and go on
        proc.wait(10)
    try:
        time.sleep(1.0)
        registry = Registry(where)  # as `simguard` would while no daemon runs
        try:
            registry.set_state(ids[2], "stopped")
        finally:
            registry.close()
        proc = start_daemon(where.data_dir, port, *db, env={
            "SIMGUARD_EXECUTOR": "ray", "SIMGUARD_RAY_ADDRESS": address})
        try:
            listed = httpx.get(f"{api}/runs", timeout=10).json()["runs"]
            assert {r["id"] for r in listed} == set(ids)
            again = wait_for(lambda: (r := httpx.get(f"{api}/runs/{ids[0]}", timeout=5)
                                      .json())["frame"] > got["frame"] + 100 and r, timeout=60)
            assert again["state"] == "running"
            # the same actor, not one reopened from a checkpoint
            assert again["resumed_from"] == got["resumed_from"] == 0
            paused = httpx.post(f"{api}/runs/{ids[0]}/pause", timeout=30).json()
            assert paused["state"] == "paused"
            assert httpx.post(f"{api}/runs/{ids[0]}/resume", timeout=30).json()["state"] == \
                "running"

            def newest(run_id: str) -> int:
                cps = httpx.get(f"{api}/runs/{run_id}/checkpoints", timeout=5).json()
                return int(cps["checkpoints"][-1]["frame"])

            swept = newest(ids[2])
            time.sleep(2.0)  # its actor would checkpoint every 100 frames
            assert newest(ids[2]) == swept
            assert httpx.get(f"{api}/runs/{ids[2]}", timeout=5).json()["state"] == "stopped"
            assert httpx.post(f"{api}/runs/{ids[2]}/stop", timeout=5).status_code == 409
            httpx.post(f"{api}/runs/{ids[0]}/stop", timeout=60)  # frees a CPU for ids[2]
            assert httpx.post(f"{api}/runs/{ids[2]}/resume", timeout=30).status_code == 200
            wait_for(lambda: httpx.get(f"{api}/runs/{ids[2]}", timeout=5).json()["frame"]
                     > swept + 100, timeout=90)
        finally:
            proc.send_signal(signal.SIGTERM)  # every actor checkpoints, and is ended
            out = proc.communicate(timeout=90)[0].decode()
        assert proc.returncode == 0, out
        # the actor checkpointed where the daemon last saw it (its own log lines reach the
        # daemon through Ray, maybe after the daemon is gone)
        rows = where.store_rows(read_only=True)
        try:
            newest = rows.rows("SELECT MAX(frame) FROM checkpoints WHERE run_id=?",
                               (ids[2],))[0][0]
        finally:
            rows.close()
        registry = Registry(where)
        try:
            rec = registry.get(ids[2])
        finally:
            registry.close()
        assert rec.state == "running"  # resumes at the next start
        assert newest == rec.status["frame"] > swept + 100
    finally:
        forget_store(where)
