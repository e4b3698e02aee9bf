from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from service_support import small_config

from service.learner import ActionCodec, DQNLearner
from service.replay import Batch


def make_learner(seed: int = 0, **overrides: object) -> DQNLearner:
    cfg = small_config(**overrides)
    codec = ActionCodec.for_space(gym.spaces.Box(-2.0, 2.0, (3,), np.float32), 5)
    return DQNLearner(cfg, 4, codec, torch.Generator().manual_seed(seed))


def fixed_batch(n: int = 32, seed: int = 0) -> Batch:
    rng = np.random.default_rng(seed)
    return Batch(rng.normal(size=(n, 4)).astype(np.float32),
                 rng.integers(0, 5, size=(n, 3)), rng.normal(size=n).astype(np.float32),
                 rng.normal(size=(n, 4)).astype(np.float32), rng.random(n) < 0.2)


def test_box_actions_are_discretised_per_dimension() -> None:
    codec = ActionCodec.for_space(gym.spaces.Box(-2.0, 1.0, (2,), np.float32), 4)
    assert (codec.dims, codec.bins) == (2, 4)
    assert codec.to_env(np.array([0, 3])).tolist() == [-2.0, 1.0]
    assert codec.to_env(np.array([1, 2])).tolist() == [-1.0, 0.0]
    discrete = ActionCodec.for_space(gym.spaces.Discrete(3, start=1), 7)
    assert (discrete.dims, discrete.bins, discrete.to_env(np.array([2]))) == (1, 3, 3)


@pytest.mark.parametrize("algo", ["dqn", "double_dqn", "dueling_dqn"])
def test_branching_head_shape_and_update_fits_a_fixed_batch(algo: str) -> None:
    learner = make_learner(algo=algo, lr=1e-2, gamma=0.0)  # gamma 0: the target is r
    batch = fixed_batch()
    q = learner.online(torch.from_numpy(batch.obs))
    assert q.shape == (32, 3, 5)
    first = learner.update(batch).loss
    for _ in range(150):
        last = learner.update(batch).loss
    assert last < 0.2 * first
    assert learner.updates == 151


def test_huber_and_mse_differ_on_large_errors() -> None:
    batch = fixed_batch()
    batch = batch._replace(reward=batch.reward * 100)
    huber = make_learner(loss="huber").update(batch).loss
    mse = make_learner(loss="mse").update(batch).loss
    assert mse > 10 * huber


def test_same_seed_same_weights_and_state_round_trip() -> None:
    a, b = make_learner(seed=5), make_learner(seed=5)
    assert all(torch.equal(x, y) for x, y in zip(a.tensors().values(), b.tensors().values(),
                                                  strict=True))
    assert not torch.equal(make_learner(seed=6).tensors()["online.torso.0.weight"],
                           a.tensors()["online.torso.0.weight"])
    batch = fixed_batch()
    for _ in range(3):
        a.update(batch)
    saved, updates = a.tensors(), a.updates
    b.load_tensors(saved, updates)  # weights, target and Adam moments
    assert a.update(batch) == b.update(batch)
    assert torch.equal(a.tensors()["optim.0.exp_avg"], b.tensors()["optim.0.exp_avg"])


def test_epsilon_schedule_is_linear_then_flat() -> None:
    learner = make_learner(epsilon_start=1.0, epsilon_end=0.1, epsilon_decay_frames=100)
    assert learner.epsilon(0) == 1.0
    assert learner.epsilon(50) == pytest.approx(0.55)
    assert learner.epsilon(1000) == pytest.approx(0.1)
