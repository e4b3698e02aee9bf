from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from service_support import small_config

from service.errors import InvalidValue
from service.learner import ActionCodec, DQNLearner, SACLearner, TD3Learner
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


# --- SAC and TD3 --------------------------------------------------------------------------

def make_ac(algo: str, seed: int = 0, **overrides: object) -> SACLearner | TD3Learner:
    cfg = small_config(env_id="Pendulum-v1", algo=algo, hidden_sizes=(32, 32), **overrides)
    codec = ActionCodec.for_space(gym.spaces.Box(-2.0, 2.0, (3,), np.float32), 5)
    cls = SACLearner if algo == "sac" else TD3Learner
    return cls(cfg, 4, codec, torch.Generator().manual_seed(seed))


def float_batch(n: int = 64, seed: int = 0) -> Batch:
    rng = np.random.default_rng(seed)
    return Batch(rng.normal(size=(n, 4)).astype(np.float32),
                 rng.uniform(-1, 1, size=(n, 3)).astype(np.float32),
                 rng.normal(size=n).astype(np.float32),
                 rng.normal(size=(n, 4)).astype(np.float32), rng.random(n) < 0.2)


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_actor_critic_fits_a_fixed_batch_and_restores_exactly(algo: str) -> None:
    learner = make_ac(algo, lr=3e-3, gamma=0.0)  # gamma 0: the critics regress onto r
    batch = float_batch()
    first = learner.update(batch).loss
    for _ in range(200):
        last = learner.update(batch).loss
    assert last < 0.1 * first
    twin = make_ac(algo, seed=9, lr=3e-3, gamma=0.0)
    twin.load_tensors(learner.tensors(), learner.updates)
    twin.generator.set_state(learner.generator.get_state())
    assert twin.update(batch) == learner.update(batch)
    assert all(torch.equal(v, twin.tensors()[k]) for k, v in learner.tensors().items())


def test_w_j_of_an_actor_critic_holds_every_network() -> None:
    sac = {k.split(".")[0] for k in make_ac("sac").policy_tensors()}
    assert sac == {"actor", "critic", "critic_target", "log_alpha"}
    td3 = {k.split(".")[0] for k in make_ac("td3").policy_tensors()}
    assert td3 == {"actor", "actor_target", "critic", "critic_target"}


def test_sac_tunes_its_entropy_coefficient_unless_fixed() -> None:
    auto, fixed = make_ac("sac"), make_ac("sac", ent_coef=0.2)
    for _ in range(5):
        auto.update(float_batch())
        fixed.update(float_batch())
    assert float(auto.log_alpha.detach()) != 0.0
    assert float(fixed.log_alpha.detach()) == pytest.approx(np.log(0.2))


def test_td3_updates_its_actor_every_policy_delay() -> None:
    learner = make_ac("td3", policy_delay=3)
    actor = {k: v.clone() for k, v in learner.actor.state_dict().items()}
    target = {k: v.clone() for k, v in learner.critic_target.state_dict().items()}
    for _ in range(2):
        learner.update(float_batch())
    assert all(torch.equal(v, learner.actor.state_dict()[k]) for k, v in actor.items())
    assert all(torch.equal(v, learner.critic_target.state_dict()[k]) for k, v in target.items())
    learner.update(float_batch())
    assert not torch.equal(actor["layers.0.weight"], learner.actor.state_dict()["layers.0.weight"])


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_actions_stay_in_bounds_random_first_then_the_policy(algo: str) -> None:
    learner = make_ac(algo, learning_starts=10)
    rng = np.random.default_rng(0)
    obs = np.ones(4, np.float32)
    warm = [learner.act(obs, 0, rng) for _ in range(50)]
    assert all(a.dtype == np.float32 and np.all(np.abs(a) <= 1.0) for a in warm)
    assert len({a.tobytes() for a in warm}) == 50  # uniform warm-up, not the policy
    greedy = learner.act(obs, 100, rng, explore=False)
    assert np.array_equal(greedy, learner.act(obs, 100, rng, explore=False))
    env = learner.to_env(np.array([-1.0, 0.0, 1.0], np.float32))
    assert env.tolist() == [-2.0, 0.0, 2.0] and env.dtype == np.float32


def test_actor_critic_needs_box_actions() -> None:
    cfg = small_config(algo="sac")  # CartPole: Discrete(2)
    codec = ActionCodec.for_space(gym.spaces.Discrete(2), 5)
    with pytest.raises(InvalidValue, match="algo='sac': needs a Box action space; CartPole-v1"):
        SACLearner(cfg, 4, codec, torch.Generator())


def test_noisy_layers_explore_without_epsilon_and_resample_per_update() -> None:
    learner = make_learner(algo="dueling_dqn", noisy=True, epsilon_start=0.0, epsilon_end=0.0)
    eps = learner.online.advantage.eps_in.clone()
    obs = np.ones(4, np.float32)
    q = learner.online(torch.from_numpy(obs)[None])
    assert np.array_equal(learner.act(obs, 0, np.random.default_rng(0)),
                          q[0].argmax(-1).numpy())  # numpy acting = the torch network
    learner.update(fixed_batch())
    assert not torch.equal(eps, learner.online.advantage.eps_in)
    assert "online.advantage.eps_in" in learner.tensors()  # the noise is checkpointed
    with pytest.raises(ValueError, match="noisy=True: noisy layers are a DQN-family option"):
        small_config(algo="sac", env_id="Pendulum-v1", noisy=True)


def test_per_weights_scale_the_loss_and_return_td() -> None:
    batch = fixed_batch()
    plain = make_learner(seed=1).update(batch)
    ones = make_learner(seed=1).update(batch._replace(weights=np.ones(32, np.float32),
                                                      slots=np.arange(32)))
    half = make_learner(seed=1).update(batch._replace(weights=np.full(32, 0.5, np.float32),
                                                      slots=np.arange(32)))
    assert plain.td_abs is None and ones.td_abs is not None and ones.td_abs.shape == (32,)
    assert ones.loss == pytest.approx(plain.loss) and half.loss == pytest.approx(plain.loss / 2)


@pytest.mark.parametrize("max_grad_norm", [None, 0.05, 1e6])
def test_fused_adam_steps_bit_for_bit_as_torch_adam_and_keeps_its_state_format(
        max_grad_norm: float | None) -> None:
    from service.learner.optim import FusedAdam

    def net() -> torch.nn.Module:
        # the last layer is never used: Adam leaves a parameter without a gradient alone
        return torch.nn.Sequential(torch.nn.Linear(5, 7), torch.nn.ReLU(), torch.nn.Linear(7, 2),
                                   torch.nn.Linear(2, 2))

    ours, theirs = net(), net()
    theirs.load_state_dict(ours.state_dict())  # the same start; the init does not matter
    fused = FusedAdam(ours.parameters(), lr=3e-3)
    reference = torch.optim.Adam(theirs.parameters(), lr=3e-3, fused=True)
    gen = torch.Generator().manual_seed(1)
    for _ in range(6):
        x = torch.randn(16, 5, generator=gen)
        fused.minimize(ours[:3](x).pow(2).mean(), max_grad_norm)
        reference.zero_grad(set_to_none=True)
        theirs[:3](x).pow(2).mean().backward()
        if max_grad_norm is not None:
            torch.nn.utils.clip_grad_norm_(theirs.parameters(), max_grad_norm)
        reference.step()
    for a, b in zip(ours.parameters(), theirs.parameters(), strict=True):
        assert torch.equal(a, b)
    mine, ref = fused.torch_adam.state_dict(), reference.state_dict()
    assert mine["param_groups"] == ref["param_groups"]
    for i, state in ref["state"].items():
        assert list(mine["state"][i]) == list(state)
        for name, value in state.items():
            assert mine["state"][i][name].dtype == value.dtype
            assert torch.equal(mine["state"][i][name], value), (i, name)


def test_fused_adam_goes_on_from_a_loaded_state_as_torch_adam_does() -> None:
    from service.learner.base import load_optim, optim_tensors
    from service.learner.optim import FusedAdam

    gen = torch.Generator().manual_seed(2)
    w = torch.nn.Parameter(torch.randn(4, generator=gen))
    fused = FusedAdam([w], lr=1e-2)
    for _ in range(3):
        fused.minimize((w * torch.randn(4, generator=gen)).sum() ** 2)
    saved, start = optim_tensors("o.", fused.torch_adam), w.detach().clone()
    x = torch.randn(4, generator=gen)
    fused.minimize((w * x).sum() ** 2)
    after = w.detach().clone()

    w2 = torch.nn.Parameter(start.clone())
    again = FusedAdam([w2], lr=1e-2)
    load_optim(again.torch_adam, {k[2:]: v for k, v in saved.items()})
    again.minimize((w2 * x).sum() ** 2)
    assert torch.equal(w2.detach(), after)


def test_critic_ensemble_members_are_independent_mlps() -> None:
    from service.learner.ac_networks import CriticEnsemble

    critic = CriticEnsemble(2, 3, 2, (8, 6), torch.Generator().manual_seed(0))
    gen = torch.Generator().manual_seed(1)
    obs, act = torch.randn(5, 3, generator=gen), torch.randn(5, 2, generator=gen)
    q = critic(obs, act)
    assert q.shape == (2, 5)
    for k in range(2):
        z = torch.cat([obs, act], dim=-1)
        for i, (w, b) in enumerate(zip(critic.weights, critic.biases, strict=True)):
            z = z @ w[k] + b[k, 0]
            z = torch.relu(z) if i < len(critic.weights) - 1 else z
        torch.testing.assert_close(q[k], z.squeeze(-1))
    torch.testing.assert_close(critic(obs, act, members=1), q[:1])
    q.sum().backward()
    assert all(w.grad is not None and w.grad.abs().sum() > 0 for w in critic.weights)


@pytest.mark.parametrize("algo", ["dueling_dqn", "sac", "td3"])
def test_reward_scale_trains_as_on_rewards_scaled_in_the_batch(algo: str) -> None:
    """reward_scale=0.25 on a batch is the same update as rewards x 0.25 at scale 1 (0.25 is
    exact in binary), and it changes the update against unscaled rewards."""
    def make(scale: float) -> DQNLearner | SACLearner | TD3Learner:
        return (make_learner(algo=algo, reward_scale=scale) if algo == "dueling_dqn"
                else make_ac(algo, reward_scale=scale))

    batch = fixed_batch() if algo == "dueling_dqn" else float_batch()
    quarter = batch._replace(reward=(batch.reward * np.float32(0.25)).astype(np.float32))
    scaled, by_hand, plain = make(0.25), make(1.0), make(1.0)
    for _ in range(3):
        scaled.update(batch)
        by_hand.update(quarter)
        plain.update(batch)
    a, b, c = scaled.policy_tensors(), by_hand.policy_tensors(), plain.policy_tensors()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not all(torch.equal(a[k], c[k]) for k in a)
