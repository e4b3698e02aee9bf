"""Deferred detection (RunConfig.detection="deferred") on real runs of ThinWall-v0: the
detectors in their own process, violations acted on late, nothing lost in the hand-off or in a
crash, a dead detector process a run error."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pytest

from service import Run, RunConfig
from service.detection.process import DetectorFailed
from service.errors import InvalidValue
from service.run import UNCHECKED


def _config(**overrides: Any) -> RunConfig:
    base: dict[str, Any] = dict(
        env_id="simguard/ThinWall-v0", seed=1, hidden_sizes=(32,), batch_size=32,
        replay_capacity=1000, block_size=100, learning_starts=100, train_every=4,
        target_update_every=100, epsilon_decay_frames=2000, detection="deferred",
        detection_lag=50)
    base.update(overrides)
    return RunConfig(**base)


def _found(run: Run) -> set[tuple[int, str]]:
    return {(v.frame, v.violation.detector) for v in run.violations()}


def test_every_violation_found_inline_is_found_deferred(tmp_path: Path) -> None:
    """on_violation=alert changes nothing the run learns, so the inline and the deferred run
    collect the same frames: the deferred one must report exactly the same findings."""
    runs = [Run.create(_config(on_violation="alert", detection=mode), tmp_path / mode)
            for mode in ("inline", "deferred")]
    try:
        for run in runs:
            run.step(1500)
        lag = runs[1].detection_lag()
        runs[1].close()  # the last verdicts come in as it stops
        reopened = Run.open(tmp_path / "deferred", runs[1].id)
        inline, deferred = _found(runs[0]), _found(reopened)
        reopened.close()
        assert len(inline) >= 3  # random exploration rams the wall from the first episodes
        assert deferred == inline
        assert lag["max"] <= 3 * 50
    finally:
        for run in runs:
            run.close()


def test_a_late_violation_restores_before_its_frame(tmp_path: Path) -> None:
    run = Run.create(_config(), tmp_path)
    try:
        run.step(1500)
        late = [r for r in run.restores() if r.reason == "late violation"]
        assert late, "no crossing in 1,500 frames of ThinWall-v0"
        by_id = {v.id: v for v in run.violations()}
        for r in late:
            assert r.mode == "exact" and r.checkpoint_frame is not None
            violation = by_id[r.violation_id]
            # the newest checkpoint at or before the glitch: what was learned from it is gone
            assert r.checkpoint_frame <= violation.frame < r.frame_before
            assert r.frames_discarded == r.frame_before - r.checkpoint_frame
            assert violation.restore_id == r.id
        assert sum(r.frames_discarded for r in late) > 0
        assert run.detection_lag()["median"] > 0
    finally:
        run.close()


def test_a_dead_detector_process_fails_the_run(tmp_path: Path) -> None:
    run = Run.create(_config(), tmp_path)
    try:
        run.step(60)
        assert run.detector is not None
        os.kill(run.detector.pid, signal.SIGKILL)
        with pytest.raises(DetectorFailed, match=r"exit code -9.*frames unchecked"):
            run.step(400)
    finally:
        run.close()


def test_deferred_detection_needs_the_guard(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="detection='deferred'"):
        _config(guard=False)
    with pytest.raises(ValueError, match="restore_new_episode=False"):
        _config(restore_new_episode=False)
    with pytest.raises(InvalidValue, match="detection='deferred'.*CartPole"):
        Run.create(_config(env_id="CartPole-v1"), tmp_path)


CRASH = textwrap.dedent("""
    import os, signal, sys
    from service import Run, RunConfig
    config = RunConfig.model_validate_json(sys.argv[2])
    run = Run.create(config, sys.argv[1])
    print(run.id, flush=True)
    run.step(int(sys.argv[3]))
    os.kill(os.getpid(), signal.SIGKILL)
""")


def _crash(data: Path, config: RunConfig, frames: int) -> str:
    done = subprocess.run([sys.executable, "-c", CRASH, str(data), config.model_dump_json(),
                           str(frames)], capture_output=True, text=True, timeout=300,
                          check=False)
    assert done.returncode == -signal.SIGKILL, done.stderr[-2000:]
    return done.stdout.split()[0]


def _kill_and_reopen(tmp_path: Path, frames: int) -> None:
    # the hand-off is longer than the run: every committed checkpoint holds unchecked frames
    config = _config(detection_lag=5000, on_violation="rollback")
    run_id = _crash(tmp_path, config, frames)
    from service.storage import Storage

    storage, _, _ = Storage.open(tmp_path, run_id)
    newest = max(storage.checkpoints)
    tensors, _ = storage.read_checkpoint(newest)
    storage.close()
    tags = tensors[UNCHECKED + "tag"].tolist()
    resets = tensors[UNCHECKED + "is_reset"].tolist()
    steps = [t for t, r in zip(tags, resets, strict=True) if not r]
    # every frame before the checkpoint is recorded unchecked, once, in order
    assert steps == list(range(newest)), (steps[:5], newest)
    run = Run.open(tmp_path, run_id)  # verifies the digest, then checks those frames
    try:
        found = run.violations()
        assert found, "ThinWall's random exploration crossed the wall: the reopen must see it"
        first = min(v.frame for v in found)
        late = [r for r in run.restores() if r.reason == "late violation"]
        assert late and late[0].checkpoint_frame <= first
        assert run.frame <= newest
    finally:
        run.close()


def test_frames_unchecked_at_a_crash_are_checked_on_reopen(tmp_path: Path) -> None:
    _kill_and_reopen(tmp_path, 350)


@pytest.mark.slow
# killed after the second checkpoint (frame 200) or later: the unchecked frames then include
# the first crossing of this seed's random exploration (frame 134)
@pytest.mark.parametrize("frames", [201, 233, 260, 333, 410, 499, 555, 620, 777, 901])
def test_sigkill_trials_with_deferred_detection(tmp_path: Path, frames: int) -> None:
    _kill_and_reopen(tmp_path, frames)


@pytest.mark.parametrize("policy", ["rollback", "alert"])
def test_late_crossings_keep_capsules_that_replay(tmp_path: Path, policy: str) -> None:
    """A deferred run's ring keeps the steps a finding can be late by (three lags), so every
    crossing found up to 150 frames late (and rolled back, or only recorded) still has its
    window stored, and it replays bit for bit."""
    from service.capsule.replay import load, replay
    from service.errors import CapsuleNotFound

    run = Run.create(_config(on_violation=policy, learning_starts=10**6), tmp_path / "d")
    run.step(800)
    run.close()
    crossings = [v for v in Run.open(tmp_path / "d", run.id).violations()
                 if v.violation.detector == "tunnelling"]
    assert crossings, "800 random frames on ThinWall-v0 crossed no wall"
    replayed = 0
    for v in crossings:
        try:
            stored = load(tmp_path / "d", run.id, v.id)
        except CapsuleNotFound:
            continue
        assert stored.capsule.frame == v.frame
        assert replay(stored).mismatch is None
        replayed += 1
    assert replayed == len(crossings), (replayed, len(crossings))


def test_late_rollback_weights_rewinds_the_learner_and_keeps_the_experience(
        tmp_path: Path) -> None:
    """late_rollback="weights": the learner's tensors become the newest checkpoint's at or
    before the glitch, the glitched transition a dead end (a copy quarantined), the frames and
    the rest of the replay memory stay, the later checkpoints (trained on the glitch) go, and
    the state is committed: it reopens to the same digest."""
    import torch

    from detectors import Violation

    run = Run.create(_config(on_violation="rollback", late_rollback="weights", guard=True),
                     tmp_path / "w")
    run.step(700)  # trains from frame 100; checkpoints every 100 frames
    assert run.detector is not None  # the real verdicts first, so that none comes in later
    run._act_on_late(run.detector.drain())
    frame_now, replay_before = run.frame, run.replay_frames()
    glitch = 450  # a frame the replay memory holds, with checkpoints before and after it
    assert glitch in replay_before
    before = max(f for f in run.storage.checkpoints if f <= glitch)
    expected, _ = run.storage.read_checkpoint(before)
    kept = run.replay.export(run.replay.first_seq_at_or_after(glitch),
                             run.replay.first_seq_at_or_after(glitch) + 1)
    run._late_rewind({glitch: (Violation("tunnelling", glitch, 2.0, "test glitch"),)})
    assert run.frame == frame_now and run.replay_frames() == replay_before
    tensors = run.learner.tensors()
    learned = [k for k in expected if k.startswith(("online.", "target.", "optim."))]
    assert learned and all(torch.equal(tensors[k], expected[k]) for k in learned)
    seq = run.replay.first_seq_at_or_after(glitch)
    row = run.replay.export(seq, seq + 1)
    assert row["reward"][0] == 0.0 and bool(row["terminated"][0])
    assert (row["obs"][0] == kept["obs"][0]).all()
    assert all(f <= before or f == frame_now for f in run.storage.checkpoints)
    digest = run.digest()
    # the repair's checkpoint committed it
    assert [v.action for v in run.violations() if v.frame == glitch] == [
        "late rollback (weights)"]
    run.close()
    again = Run.open(tmp_path / "w", run.id)
    try:
        assert again.digest() == digest
        assert [v.action for v in again.violations() if v.frame == glitch] == [
            "late rollback (weights)"]
        assert again.restores() == []
    finally:
        again.close()


def test_late_rollback_weights_on_thinwall_never_moves_the_frames_back(
        tmp_path: Path) -> None:
    run = Run.create(_config(on_violation="rollback", late_rollback="weights"), tmp_path / "t")
    frames = []
    for _ in range(12):
        run.step(100)
        frames.append(run.frame)
    run.close()
    again = Run.open(tmp_path / "t", run.id)
    try:
        actions = {v.action for v in again.violations()}
        assert frames == sorted(frames) and frames[-1] == 1200
        assert actions == {"late rollback (weights)"}, actions
        assert again.restores() == []
    finally:
        again.close()


def test_train_on_checked_never_samples_an_uncleared_frame(tmp_path: Path) -> None:
    """train_on="checked": every batch the learner draws is of frames the detector cleared
    and the run acted on; late crossings become dead ends in place: no restore, the frames
    never move back, and each is recorded as a late dead end."""
    from service.replay import ReplayMemory

    run = Run.create(_config(on_violation="rollback", train_on="checked"), tmp_path / "c")
    drawn: list[tuple[int, int]] = []  # (newest frame sampled, frames released then)
    sample = ReplayMemory.sample

    def watched(self: ReplayMemory, *args: Any, **kwargs: Any) -> Any:
        batch = sample(self, *args, **kwargs)
        rows = self.export(self.start, self.added)
        sampled = {bytes(o) for o in batch.obs}
        newest = max(int(f) for f, o in zip(rows["frame"], rows["obs"], strict=True)
                     if bytes(o) in sampled)
        drawn.append((newest, run.detector.released_frame))
        return batch

    ReplayMemory.sample = watched  # type: ignore[method-assign]
    try:
        frames = []
        for _ in range(10):
            run.step(100)
            frames.append(run.frame)
    finally:
        ReplayMemory.sample = sample  # type: ignore[method-assign]
    run.close()
    assert drawn and all(newest <= released for newest, released in drawn)
    assert frames == sorted(frames)
    again = Run.open(tmp_path / "c", run.id)
    try:
        actions = {v.action for v in again.violations()}
        assert actions == {"late dead end"}, actions
        assert again.restores() == []
    finally:
        again.close()


def test_train_on_checked_needs_deferred_detection() -> None:
    # the model's ValidationError (a ValueError) carries the field and the value
    with pytest.raises(ValueError, match="train_on='checked'.*detection='deferred'"):
        _config(detection="inline", train_on="checked")
    with pytest.raises(ValueError, match="train_on='checked'.*prioritized"):
        _config(train_on="checked", prioritized=True)
