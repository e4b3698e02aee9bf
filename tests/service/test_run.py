from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
from service_support import small_config

from service import Run
from service.errors import Conflict, InvalidFrame, InvalidValue, NotFound


def test_checkpoint_every_block_captures_state_when_step_returns(
        make_run: Callable[..., Run]) -> None:
    run = make_run()
    live = {}
    for _ in range(6):
        run.step(100)
        live[run.frame] = run.digest()
    cps = run.checkpoints()
    assert [c.frame for c in cps] == [0, 100, 200, 300, 400, 500, 600]
    assert all(live[c.frame] == c.digest for c in cps if c.frame in live)
    assert run.replay_frames() == list(range(200, 600))


def test_same_seed_same_digests_other_seed_differs(tmp_path: Path) -> None:
    digests = []
    for seed in (3, 3, 4):
        with Run.create(small_config(seed=seed), tmp_path / f"d{len(digests)}") as run:
            run.step(250)
            digests.append(run.digest())
    assert digests[0] == digests[1] != digests[2]


def test_close_then_open_gives_same_digest_and_training_continues(tmp_path: Path) -> None:
    run = Run.create(small_config(), tmp_path)
    run.step(345)  # not a block boundary: close writes a checkpoint of this state
    before, frames, run_id = run.digest(), run.replay_frames(), run.id
    run.close()
    again = Run.open(tmp_path, run_id)
    assert again.digest() == before and again.replay_frames() == frames and again.frame == 345
    again.step(200)
    assert again.frame == 545 and again.checkpoints()[-1].frame == 500
    again.close()


def test_open_errors(tmp_path: Path) -> None:
    run = Run.create(small_config(), tmp_path)
    with pytest.raises(Conflict, match="open in another process"):
        Run.open(tmp_path, run.id)
    with pytest.raises(NotFound, match="nope"):
        Run.open(tmp_path, "nope")
    run.close()


def test_restore_refuses_future_and_too_old_frames(make_run: Callable[..., Run]) -> None:
    run = make_run(retention_bytes=1 << 16)
    run.step(1500)
    oldest = run.oldest_restorable_frame()
    assert oldest > 0, "the retention budget should have dropped old checkpoints"
    assert sum(1 for _ in run.checkpoints()) < 16
    with pytest.raises(InvalidFrame, match="in the future"):
        run.restore(1501)
    with pytest.raises(InvalidFrame, match=f"oldest restorable frame is {oldest}"):
        run.restore(oldest - 1)
    report = run.restore(oldest)
    assert report.checkpoint_frame == oldest


def test_episode_metrics_and_restore_records_are_stored(make_run: Callable[..., Run]) -> None:
    run = make_run()
    run.step(400)
    report = run.restore(250)
    assert (report.checkpoint_frame, report.frames_discarded, report.mode) == (200, 200, "exact")
    assert run.frame == 200
    rows = run.restores()
    assert len(rows) == 1 and rows[0].target_frame == 250 and rows[0].reason == "manual"
    n = run.storage.db.rows("SELECT COUNT(*), MAX(frame) FROM metrics")[0]
    assert n[0] > 5 and n[1] <= 200  # episode returns after the restored frame are gone


def test_after_a_restore_exploration_is_reseeded_and_deterministic(tmp_path: Path) -> None:
    def continuation(name: str) -> tuple[list[float], list[float]]:
        with Run.create(small_config(), tmp_path / name) as run:
            run.step(300)
            original = run.replay.export(200, 300)["obs"][:, 0].tolist()
            run.restore(200)
            run.step(100)
            again = run.replay.export(200, 300)["obs"][:, 0].tolist()
            return original, again

    original, again = continuation("a")
    assert again != original  # a fresh episode from a recorded seed, not the same glitch
    assert continuation("b") == (original, again)  # and reproducible


def test_bad_restore_mode_names_the_field(make_run: Callable[..., Run]) -> None:
    run = make_run()
    run.step(100)
    with pytest.raises(InvalidValue, match="mode='fuzzy'"):
        run.restore(50, mode="fuzzy")


def test_continue_episode_puts_physics_back(make_run: Callable[..., Run]) -> None:
    from service.envs import physics_state

    run = make_run(env_id="Hopper-v5", restore_new_episode=False, epsilon_decay_frames=50)
    run.step(100)
    while run.episode.needs_reset:  # find a checkpoint taken in the middle of an episode
        run.step(100)
    c, state, obs = run.frame, physics_state(run.env).copy(), run.obs.copy()
    length = run.episode.length
    run.step(150)
    run.restore(c)
    assert (physics_state(run.env) == state).all()
    assert (run.obs == obs).all() and run.episode.length == length
    run.step(50)
    assert run.frame == c + 50


def test_humanoid_trains_with_a_branching_head(make_run: Callable[..., Run]) -> None:
    run = make_run(env_id="Humanoid-v5", learning_starts=40, train_every=2, action_bins=3)
    assert (run.codec.dims, run.codec.bins) == (17, 3)  # 51 outputs, not 3 ** 17
    run.step(120)
    assert run.learner.updates > 0
    assert run.frame == 120 or run.restores()  # a rollback moves the frame back
    assert run.guard is not None


def test_progress_reports_the_state_now(make_run: Callable[..., Run]) -> None:
    run = make_run(replay_capacity=400, block_size=100)
    first = run.progress()
    assert (first.frame, first.replay_window, first.replay_size) == (0, None, 0)
    assert first.episode_ended and first.epsilon == 1.0
    run.step(650)
    now = run.progress()
    held = run.replay_frames()
    assert now.frame == 650 and now.replay_size == len(held) == 400 == now.replay_capacity
    assert now.replay_window == (held[0], held[-1]) == (250, 649)
    assert now.updates > 0 and now.loss is not None and 0.0 < now.epsilon < 1.0
    assert now.episodes >= 2 and now.last_return is not None  # CartPole episodes are short


def test_reopening_at_an_earlier_frame_is_recorded_as_a_restore(tmp_path: Path) -> None:
    run = Run.create(small_config(), tmp_path)
    run.step(500)
    run.close()
    again = Run.open(tmp_path, run.id, at_frame=250)
    assert again.frame == 200
    (record,) = again.restores()
    assert record.reason == "reopened at_frame=250" and record.mode == "exact"
    assert (record.checkpoint_frame, record.frame_before, record.frame_after) == (200, 500, 200)
    assert record.frames_discarded == 300 and record.weights_source == "checkpoint@200"
    assert max(c.frame for c in again.checkpoints()) == 200
    again.close()
    with Run.open(tmp_path, run.id) as same:  # the newest is now 200: nothing more to record
        assert len(same.restores()) == 1
