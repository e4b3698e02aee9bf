"""Paper mode: the three cases of section III-3, each with the frames and weight snapshot it
must yield. Capacity 400, block 100, now = 650: the replay memory holds frames [250, 650) and
B_3 = frames [200, 300) is the newest (partly) evicted block.

Every case runs for every kind of learner: W_j is the learner's policy_tensors (the DQN
family's online network; every network of SAC and TD3, targets included). With prioritized
replay the paper mode keeps the priorities of the transitions it keeps, and the transitions it
puts back from a block enter with the largest priority so far, as new ones do.

Part of the storage contract: every case runs on each store (`make_stored_run`: embedded, and
PostgreSQL when a server is given)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
import torch

from service import Run

NOW = 650
PENDULUM = {"env_id": "Pendulum-v1"}
LEARNERS: dict[str, dict[str, Any]] = {
    "double_dqn": {},
    "dueling_noisy_per": {"algo": "dueling_dqn", "noisy": True, "prioritized": True},
    "sac": {**PENDULUM, "algo": "sac"},
    "td3_per": {**PENDULUM, "algo": "td3", "prioritized": True},
}


@pytest.fixture(params=sorted(LEARNERS))
def learner(request: pytest.FixtureRequest) -> dict[str, Any]:
    return LEARNERS[request.param]


def equal_weights(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def trained_run(make_stored_run: Callable[..., Run], learner: dict[str, Any]
                ) -> tuple[Run, dict[int, dict[str, torch.Tensor]]]:
    """Train to NOW, keeping the policy weights seen as each block began to be evicted."""
    run = make_stored_run(replay_capacity=400, block_size=100, learning_starts=20, train_every=1,
                   **learner)
    snapshots = {0: run.learner.policy_tensors()}
    for frame in (400, 500, 600):  # the next add evicts the first frame of B_1, B_2, B_3
        run.step(frame - run.frame)
        snapshots[(frame - 400) // 100 + 1] = run.learner.policy_tensors()
    run.step(NOW - run.frame)
    assert run.replay_frames() == list(range(250, NOW))
    return run, snapshots


def test_case_1_drops_newest_transitions_keeps_weights(make_stored_run: Callable[..., Run],
                                                       learner: dict[str, Any]) -> None:
    run, _ = trained_run(make_stored_run, learner)
    everything = run.learner.tensors()  # networks, targets, optimizer moments
    prio = run.replay.priorities.leaves() if run.replay.priorities is not None else None
    report = run.restore(500, mode="paper")  # N = 150, R = 250 >= block_size
    assert (report.case, report.weights_source, report.frames_discarded) == (1, "unchanged", 150)
    assert run.replay_frames() == list(range(250, 500))
    assert equal_weights(run.learner.tensors(), everything)
    assert run.frame == 500
    if prio is not None:  # kept transitions keep theirs, discarded slots have none
        kept = np.arange(250, 500) % 400
        after = run.replay.priorities.leaves()
        assert np.array_equal(after[kept], prio[kept])
        assert not after[np.arange(500, 650) % 400].any()


def test_case_2_puts_block_t_back_and_loads_w_t(make_stored_run: Callable[..., Run],
                                                learner: dict[str, Any]) -> None:
    run, snaps = trained_run(make_stored_run, learner)
    prio = run.replay.priorities
    report = run.restore(300, mode="paper")  # N = 350, R = 50: 0 < R < block_size
    assert (report.case, report.weights_source) == (2, "W_3")
    assert run.replay_frames() == list(range(200, 300))  # B_3 back at the old end
    assert equal_weights(run.learner.policy_tensors(), snaps[3])
    assert not equal_weights(snaps[3], snaps[2])
    assert 3 not in run.storage.weights  # consumed
    assert run.frame == 300 and run.checkpoints()[-1].frame == 300
    if prio is not None:  # B_3's frames [200, 250) came back from its block: newest priority
        leaves = prio.leaves()
        assert np.all(leaves[200:250] == prio.max_priority ** prio.alpha)
        assert leaves[250:300].min() < leaves[200]  # kept: priorities updates gave them


def test_case_3_refills_two_older_blocks_and_loads_w_t_q_1(make_stored_run: Callable[..., Run],
                                                           learner: dict[str, Any]) -> None:
    run, snaps = trained_run(make_stored_run, learner)
    report = run.restore(120, mode="paper")  # N = 530, R = -130, q = 1: B_1, B_2, W_1
    assert (report.case, report.weights_source) == (3, "W_1")
    assert run.replay_frames() == list(range(0, 120))
    assert equal_weights(run.learner.policy_tensors(), snaps[1])
    assert set(run.storage.weights) == {0}
    assert [b for b in run.storage.blocks] == [1]  # B_2's frames >= 120 were discarded


def test_case_3_reaching_the_first_block_uses_initial_weights(
        make_stored_run: Callable[..., Run], learner: dict[str, Any]) -> None:
    run, snaps = trained_run(make_stored_run, learner)
    report = run.restore(40, mode="paper")  # R = -210, q = 2: B_0 does not exist, W_0
    assert (report.case, report.weights_source) == (3, "W_0")
    assert run.replay_frames() == list(range(0, 40))
    assert equal_weights(run.learner.policy_tensors(), snaps[0])


@pytest.mark.parametrize("name", ["double_dqn", "td3_per"])  # the cases above cover the rest
@pytest.mark.parametrize("target", [500, 300, 120])
def test_training_continues_and_reopens_after_a_paper_restore(
        make_stored_run: Callable[..., Run], name: str, target: int) -> None:
    run, _ = trained_run(make_stored_run, LEARNERS[name])
    run.restore(target, mode="paper")
    digest = run.digest()
    assert run.checkpoints()[-1].digest == digest
    run.close()
    run = Run.open(run.storage.where, run.id)
    assert run.digest() == digest
    run.step(350)
    assert run.frame == target + 350
    assert run.replay_frames()[-1] == target + 349
    run.close()
