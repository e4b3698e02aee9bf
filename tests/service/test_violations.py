"""on_violation policies against real physics glitches: Hopper-v5 with its timestep raised
(a real MuJoCo model whose integration then tunnels and gains energy)."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import gymnasium
import pytest

from service import Run


def coarse_hopper(tmp_path: Path, timestep: str) -> dict[str, str]:
    src = Path(os.path.dirname(gymnasium.__file__)) / "envs/mujoco/assets/hopper.xml"
    xml = src.read_text().replace('timestep="0.002"', f'timestep="{timestep}"')
    dst = tmp_path / f"hopper-{timestep}.xml"
    dst.write_text(xml)
    return {"xml_file": str(dst)}


def hopper(make_run: Callable[..., Run], tmp_path: Path, timestep: str, **kw: object) -> Run:
    return make_run(env_id="Hopper-v5", env_kwargs=coarse_hopper(tmp_path, timestep),
                    action_bins=3, epsilon_decay_frames=100_000, **kw)


def test_guard_is_on_by_default_for_mujoco_only(make_run: Callable[..., Run]) -> None:
    assert make_run(env_id="Hopper-v5").guard is not None
    assert make_run().guard is None  # CartPole


def test_alert_records_and_keeps_the_transition(make_run: Callable[..., Run],
                                                tmp_path: Path) -> None:
    run = hopper(make_run, tmp_path, "0.02", on_violation="alert")
    run.step(300)
    found = run.violations()
    assert found, "the coarse Hopper should glitch within 300 frames"
    assert all(v.action == "alert" and v.violation.frame == v.frame for v in found)
    assert {v.frame for v in found} <= set(run.replay_frames())
    assert run.restores() == []


def test_quarantine_keeps_violating_episode_tail_out(make_run: Callable[..., Run],
                                                     tmp_path: Path) -> None:
    run = hopper(make_run, tmp_path, "0.02", on_violation="quarantine", glitch_terminal=False)
    run.step(300)
    found = run.violations()
    assert found
    held = run.replay.export(run.replay.start, run.replay.added)
    by_episode: dict[int, int] = {}
    for v in found:
        by_episode[v.episode] = min(v.frame, by_episode.get(v.episode, v.frame))
    for frame, episode in zip(held["frame"], held["episode"], strict=True):
        assert frame < by_episode.get(int(episode), frame + 1)
    stored = run.storage.db.rows("SELECT COUNT(*) FROM quarantine")[0][0]
    assert stored >= len({v.frame for v in found})


@pytest.mark.parametrize("policy", ["quarantine", "rollback"])
def test_glitch_terminal_stores_the_glitch_as_a_dead_end(make_run: Callable[..., Run],
                                                         tmp_path: Path, policy: str) -> None:
    run = hopper(make_run, tmp_path, "0.02", on_violation=policy, glitch_terminal=True)
    run.step(300)
    assert run.frame == 300  # a rolled-back glitch's frame is taken by its dead end
    first = {}
    for v in run.violations():
        first[v.episode] = min(v.frame, first.get(v.episode, v.frame))
    assert first
    held = run.replay.export(run.replay.start, run.replay.added)
    rows = {int(f): i for i, f in enumerate(held["frame"])}
    for episode, frame in first.items():
        i = rows[frame]  # the violating step is kept, as a terminal step without reward
        assert held["terminated"][i] and held["reward"][i] == 0.0
        later = [f for f, e in zip(held["frame"], held["episode"], strict=True)
                 if int(e) == episode and f > frame]
        assert later == []  # the rest of the episode stays out


@pytest.mark.parametrize("mode", ["exact", "paper"])
def test_rollback_restores_before_the_violation(make_run: Callable[..., Run], tmp_path: Path,
                                                mode: str) -> None:
    run = hopper(make_run, tmp_path, "0.01", on_violation="rollback", restore_mode=mode)
    run.step(700)
    restores, found = run.restores(), run.violations()
    assert restores, "the coarse Hopper should glitch within 700 frames"
    ids = {v.id: v for v in found}
    for r in restores:
        assert r.reason == "violation" and r.mode == mode
        cause = ids[r.violation_id]
        assert r.target_frame == cause.frame and cause.action == "rollback"
        assert r.frame_after <= cause.frame and r.quarantined >= 1
    assert not any(run.replay.export(run.replay.start, run.replay.added)["flagged"])
    # after a rollback the run moves on: reseeded exploration, fresh episode
    assert run.frame > restores[-1].frame_after


def test_manual_restore_keeps_discarded_flagged_transitions_apart(
        make_run: Callable[..., Run], tmp_path: Path) -> None:
    run = hopper(make_run, tmp_path, "0.02", on_violation="alert")
    run.step(300)
    flagged = sorted({v.frame for v in run.violations() if v.frame >= 100})
    assert flagged
    report = run.restore(150)  # back to checkpoint 100: frames 100..299 are discarded
    assert report.quarantined == len(flagged)
    rows = run.storage.db.rows(
        "SELECT frame, reason, restore_id FROM quarantine ORDER BY frame")
    assert [r[0] for r in rows] == flagged
    assert all(r[1] == "discarded by restore" and r[2] == report.id for r in rows)
    assert all(v.restore_id == report.id for v in run.violations() if v.frame >= 100)
