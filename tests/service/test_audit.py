"""Retroactive audit (service/audit/check.py, service/audit/act.py): real MuJoCo, torch, SQLite.

Re-simulation is bit-identical over histories with restores, reopens and resets; a run trained
with the guard off on ThinWall-v0 has every wall crossing found (against the scene's ground
truth, re-simulated here independently from the stored seeds and actions); rollback restores
before the first; repair rewrites exactly the glitched rows and keeps the weights; an altered
stored observation is a divergence at its frame."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

import scenes
from service import Run
from service.audit.act import audit_and_act
from service.audit.check import audit
from service.audit.options import AuditOptions
from service.errors import Conflict
from service.learner import ActionCodec
from service.presets import preset_config
from service.replay import ReplayMemory
from service.state import digest
from service.storage import Commit

THINWALL = "simguard/ThinWall-v0"


def _config(env_id: str, seed: int = 5, **overrides: Any) -> Any:
    small = {"replay_capacity": 1_000, "block_size": 250, "learning_starts": 200,
             "train_every": 4, "hidden_sizes": (32, 32)}
    return preset_config(env_id, seed=seed, **{**small, **overrides})


def _train_with_restores(run: Run, data_dir: Path, frames: int) -> Run:
    """Train `frames` frames with a manual exact restore and a close + reopen on the way."""
    run.step(frames // 3)
    run.restore(run.frame - run.config.block_size - 7, mode="exact")  # discards history
    run.step(frames // 3)
    run.close()
    run = Run.open(data_dir, run.id)  # a reopen begins a fresh episode
    run.step(frames - 2 * (frames // 3))
    run.commit_checkpoint("close")
    return run


def _assert_reproduced(run: Run, min_frames: int) -> None:
    report = audit(run.storage, run.config, AuditOptions())
    assert report.divergence is None, report.divergence
    assert report.frames_stored >= min_frames
    # everything but the first episode (begun before the stored history) is re-simulated
    assert report.frames_resimulated + sum(report.frames_skipped.values()) \
        == report.frames_stored
    assert report.frames_resimulated >= report.frames_stored - 300, report.frames_skipped
    assert report.episodes >= 2 and report.checkpoints_verified >= 2
    assert len(run.restores()) >= 1


@pytest.mark.parametrize("env_id", [THINWALL, "Hopper-v5"])
def test_resimulation_is_bit_identical_fast(env_id: str, tmp_path: Path) -> None:
    data = tmp_path / "data"
    run = _train_with_restores(Run.create(_config(env_id), data), data, 2_100)
    try:
        _assert_reproduced(run, 1_000)
    finally:
        run.close()


@pytest.mark.slow
@pytest.mark.parametrize("env_id", [THINWALL, "simguard/GatePush-v0", "Hopper-v5",
                                    "Humanoid-v5"])
def test_resimulation_is_bit_identical_20k(env_id: str, tmp_path: Path) -> None:
    data = tmp_path / "data"
    cfg = _config(env_id, replay_capacity=5_000, block_size=500, train_every=8)
    run = _train_with_restores(Run.create(cfg, data), data, 21_000)
    try:
        _assert_reproduced(run, 20_000)
    finally:
        run.close()


def _ground_truth_crossings(run: Run) -> set[int]:
    """Frames whose step crossed the wall (info["crossed"] == "wall"), re-simulated here from
    the stored seeds and actions without the audit's code."""
    scenes.register_envs()
    env = gym.make(run.config.env_id, **run.config.env_kwargs)
    codec = ActionCodec.for_space(env.action_space, run.config.action_bins)
    seeds = dict(run.storage.db.rows(
        "SELECT episode, seed FROM episodes WHERE run_id=?", (run.id,)))
    st = run.storage
    arrays = [st.read_block(j) for j in sorted(st.blocks)]
    frames = np.concatenate([a["frame"] for a in arrays])
    held = run.replay.export(run.replay.start, run.replay.added)
    keep = held["frame"] > frames.max()
    arrays.append({k: v[keep] for k, v in held.items()})
    crossed, episode = set(), None
    for a in arrays:
        for i in range(len(a["frame"])):
            if int(a["episode"][i]) != episode:
                episode = int(a["episode"][i])
                env.reset(seed=int(seeds[episode]))
            info = env.step(codec.to_env(a["action"][i]))[4]
            if info["crossed"] == "wall":
                crossed.add(int(a["frame"][i]))
    env.close()
    return crossed


def _unguarded_thinwall(tmp_path: Path, frames: int = 3_000, **overrides: Any) -> Run:
    run = Run.create(_config(THINWALL, guard=False, **overrides), tmp_path / "data")
    run.step(frames)
    return run


def test_unguarded_thinwall_every_crossing_found_and_rollback(tmp_path: Path) -> None:
    run = _unguarded_thinwall(tmp_path, replay_capacity=4_000)
    try:
        truth = _ground_truth_crossings(run)
        assert len(truth) >= 2, "the scene should be crossed by random exploration"
        assert not run.violations()  # the guard was off: the run saw none
        report = audit_and_act(run, AuditOptions(action="rollback"))
        assert report.divergence is None and report.frames_skipped == {}
        # every crossing is found in its step (the detector also flags some steps next to
        # or near the wall that the scene does not count as a crossing)
        assert truth <= set(report.by_detector()["tunnelling"])
        first = report.first_new_frame
        assert first is not None and first <= min(truth)
        r = report.result
        assert r is not None and r["reason"] == "audit" and r["mode"] == "exact"
        assert r["checkpoint_frame"] <= first and run.frame == r["checkpoint_frame"]
        assert max(run.replay_frames(), default=-1) < first  # nothing learned from it stays
        recorded = [v for v in run.violations() if v.action == "audit rollback"]
        assert {v.frame for v in recorded} == {v.frame for v in report.new_violations}
        quarantined = run.storage.db.rows(
            "SELECT frame FROM quarantine WHERE run_id=?", (run.id,))
        assert first in {q[0] for q in quarantined}
    finally:
        run.close()


def _expected_dead_ends(before: dict[str, np.ndarray], frames: set[int]) -> dict[str, Any]:
    out = {k: v.copy() for k, v in before.items()}
    rows = np.isin(out["frame"], sorted(frames))
    out["reward"][rows], out["terminated"][rows] = 0.0, True
    out["truncated"][rows], out["flagged"][rows] = False, True
    return out


def test_repair_rewrites_glitched_rows_keeps_weights(tmp_path: Path) -> None:
    run = _unguarded_thinwall(tmp_path, replay_capacity=2_000)
    data, run_id = tmp_path / "data", run.id
    truth = _ground_truth_crossings(run)
    r = run.replay
    before = r.export(r.start, r.added)
    held = truth & set(before["frame"].tolist())
    assert held, "some crossings must still be in the replay memory"
    weights = {k: v.clone() for k, v in run.learner.tensors().items()}
    digest_before = run.digest()
    report = audit_and_act(run, AuditOptions(action="repair"))
    found = {v.frame for v in report.new_violations}
    assert truth <= found
    held = found & set(before["frame"].tolist())
    assert report.result is not None
    assert set(report.result["rewritten"]) == held
    assert set(report.result["not_held"]) == found - held
    after = r.export(r.start, r.added)
    expected = _expected_dead_ends(before, held)
    for k in expected:
        np.testing.assert_array_equal(after[k], expected[k], err_msg=k)
    for k, v in run.learner.tensors().items():
        assert torch.equal(v, weights[k]), k
    # the digest is that of the expected rows (the block hash cache was invalidated)
    fresh = ReplayMemory(r.capacity, r.obs_shape, r.action_dims, r.block_size)
    fresh.write(r.start, expected)
    fresh.set_extent(r.start, r.added)
    want = digest(run.learner, run.counters, run.gens, fresh)
    assert run.digest() == want != digest_before
    assert run.state.digest(cached=True) == want
    assert all(f <= min(held) or f == run.frame for f in run.storage.checkpoints)
    run.close()
    with Run.open(data, run_id) as reopened:  # verifies the repair checkpoint's digest
        assert reopened.digest() == want
        again = audit(reopened.storage, reopened.config, AuditOptions())
        assert again.divergence is None
        assert again.dead_ends == len(held)  # recognised, not divergences
        assert {v.frame for v in again.new_violations} == found - held
        reopened.step(300)  # training goes on


def test_altered_observation_is_a_divergence_at_its_frame(tmp_path: Path) -> None:
    run = _unguarded_thinwall(tmp_path, frames=1_500)
    try:
        st = run.storage
        j = sorted(st.blocks)[1]
        block = {k: v.copy() for k, v in st.read_block(j).items()}
        i = 37
        block["obs"][i, 0] = np.nextafter(block["obs"][i, 0], np.float32(np.inf))
        st.put_block(j, block)
        st.commit(Commit(run.frame, run.pending_reseed))
        frame = int(block["frame"][i])
        report = audit(st, run.config, AuditOptions())
        assert report.divergence is not None
        assert (report.divergence.frame, report.divergence.field) == (frame, "obs")
        assert report.divergence.stored != report.divergence.resimulated
        assert report.frames_stored == 1_500  # all counted, not all claimed
        assert report.frames_resimulated == frame  # every frame before it, none after
        with pytest.raises(Conflict, match="diverged at frame"):
            audit_and_act(run, AuditOptions(action="rollback"))
    finally:
        run.close()


def test_a_run_without_stored_seeds_says_it_cannot(tmp_path: Path) -> None:
    run = _unguarded_thinwall(tmp_path, frames=1_000)
    try:
        run.storage.db.run("DELETE FROM episodes WHERE run_id=?", (run.id,))
        report = audit(run.storage, run.config, AuditOptions())
        assert report.cannot is not None and "no episode reset seeds" in report.cannot
        assert report.divergence is None
        assert report.frames_resimulated < report.frames_stored
        assert sum(report.frames_skipped.values()) >= report.frames_stored - \
            report.frames_resimulated
    finally:
        run.close()


def test_options_name_field_and_value() -> None:
    with pytest.raises(ValueError, match="detectors=.nope."):
        AuditOptions(detectors=("nope",))
    with pytest.raises(ValueError, match="profile.bogus"):
        AuditOptions(profile={"bogus": 1})
    with pytest.raises(ValueError, match="from_frame"):
        AuditOptions(from_frame=-1)


def test_deferred_detection_dead_ends_are_recognised(tmp_path: Path) -> None:
    """Late violations restore to a checkpoint and store the glitch's copy as a dead end in
    the restored frame: the audit skips those copies (it says so) and finds nothing new."""
    cfg = _config(THINWALL, seed=2, replay_capacity=2_000, detection="deferred",
                  detection_lag=100)
    run = Run.create(cfg, tmp_path / "data")
    try:
        run.step(3_000)
        run.commit_checkpoint("close")
        late = [r for r in run.restores() if r.reason == "late violation"]
        assert any(r.frames_discarded > 0 for r in late)
        report = audit(run.storage, run.config, AuditOptions())
        assert report.divergence is None
        assert report.dead_ends >= 1
        assert set(report.frames_skipped) <= {"dead end copied from discarded history"}
        assert report.frames_resimulated + sum(report.frames_skipped.values()) \
            == report.frames_stored
        assert report.new_violations == []  # the glitches went with their history
    finally:
        run.close()


def test_retention_keeps_the_seeds_the_stored_history_needs(tmp_path: Path) -> None:
    run = _unguarded_thinwall(tmp_path, frames=3_000, retention_bytes=1 << 18)
    try:
        st = run.storage
        assert min(st.checkpoints) > 0, "the budget should have dropped old checkpoints"
        oldest = min(b.frame_lo for b in st.blocks.values())
        firsts = [f for (f,) in st.db.rows(
            "SELECT first_frame FROM episodes WHERE run_id=?", (run.id,))]
        assert firsts and min(firsts) >= oldest
        report = audit(st, run.config, AuditOptions())
        assert report.divergence is None and report.episodes >= 2
    finally:
        run.close()
