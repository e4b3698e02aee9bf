"""Violations through the API from real training: on ThinWall-v0 random exploration sends the
ball through the thin wall within a few hundred frames, and the tunnelling detector reports it
(on_violation=alert keeps the run going). Slow: ~30 s."""

from __future__ import annotations

import pytest

from tests.api.api_support import wait_for

RUNS = "/api/v1/runs"
CONFIG = dict(env_id="simguard/ThinWall-v0", seed=3, hidden_sizes=[64, 64],
              replay_capacity=20000, block_size=1000, learning_starts=1000,
              epsilon_decay_frames=20000, on_violation="alert")


@pytest.mark.slow
def test_violations_with_evidence_filters_and_counters(make_client) -> None:
    c = make_client(max_concurrent_runs=1)
    run_id = c.post(RUNS, json=CONFIG).json()["id"]
    rows = wait_for(lambda: c.get(f"{RUNS}/{run_id}/violations").json()["violations"],
                    timeout=240, every=2)
    first = rows[0]
    assert first["evidence"] and first["action"] == "alert" and first["frame"] > 0
    det = first["detector"]
    only = c.get(f"{RUNS}/{run_id}/violations", params={"detector": det}).json()["violations"]
    assert only and all(v["detector"] == det for v in only)
    bogus = c.get(f"{RUNS}/{run_id}/violations", params={"detector": "nosuch"})
    assert bogus.status_code == 422 and "nosuch" in bogus.text  # not an empty list
    newer = c.get(f"{RUNS}/{run_id}/violations", params={"since_id": first["id"]}).json()
    assert all(v["id"] > first["id"] for v in newer["violations"])
    run = c.get(f"{RUNS}/{run_id}").json()
    assert run["violations"][det] >= 1
    assert f'simguard_violations_total{{run="{run_id}",detector="{det}"}}' in c.get(
        "/metrics").text
