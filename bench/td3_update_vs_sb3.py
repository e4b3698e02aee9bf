"""simguard's TD3 update (the Python one, which the native one equals to float rounding) against
Stable-Baselines3's TD3.train, numerically: both start from
the same weights (SB3's, copied into ours), see the same batches and take one update each per
batch; after each, the largest absolute difference of every network's weights is printed.

    python bench/td3_update_vs_sb3.py [--updates 6] [--env HalfCheetah-v5]

Target policy smoothing is off on both sides (target_noise 0): its noise comes from different
generators (SB3 draws from torch's global one), and with it on the two could not meet. Two
rows per update: simguard's critic loss as it is (0.5 * sum over the critics of the MSE, as
SB3's SAC has it) and the same loss times 2 (SB3's TD3 has no 0.5). Under Adam a constant
factor on the loss changes a step only where a gradient is as small as eps (1e-8): the second
row shows whether anything else differs. Needs the `bench` extra (stable-baselines3).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

OBS_NOISE = 0.1


@contextmanager
def td3_critic_loss_times(factor: float) -> Iterator[None]:
    """TD3's critic loss times `factor` in this process while the block runs (the learner
    reads `critic_loss` from its module at each update); service/ itself is not changed. The
    factor goes into the Python update, so learners made in the block run it (the native
    update, service/learner/native, is that update to float rounding)."""
    import service.learner.native as native_module
    import service.learner.td3 as td3_module
    from service.learner.actor_critic import critic_loss

    def scaled(q: torch.Tensor, y: torch.Tensor, weights: np.ndarray | None) -> Any:
        loss, td_abs = critic_loss(q, y, weights)
        return factor * loss, td_abs

    load = native_module.load
    td3_module.critic_loss = scaled
    native_module.load = lambda: "td3_critic_loss_times: the loss is scaled in the Python update"
    try:
        yield
    finally:
        td3_module.critic_loss = critic_loss
        native_module.load = load


def linears(seq: torch.nn.Module) -> list[torch.nn.Linear]:
    return [m for m in seq.modules() if isinstance(m, torch.nn.Linear)]


def copy_sb3_weights(ours: Any, sb: Any) -> None:
    """Ours := SB3's (actor, critics, and both targets)."""
    with torch.no_grad():
        for mine, theirs in ((ours.actor, sb.actor.mu), (ours.actor_target, sb.actor_target.mu)):
            for a, b in zip(mine.layers, linears(theirs), strict=True):
                a.weight.copy_(b.weight)
                a.bias.copy_(b.bias)
        for mine, theirs in ((ours.critic, sb.critic), (ours.critic_target, sb.critic_target)):
            for k, q in enumerate(theirs.q_networks):
                for layer, b in enumerate(linears(q)):
                    mine.weights[layer][k].copy_(b.weight.t())
                    mine.biases[layer][k, 0].copy_(b.bias)


def differences(ours: Any, sb: Any) -> dict[str, float]:
    """Largest |ours - SB3's| over each network's weights and biases."""
    def actor(mine: Any, theirs: Any) -> float:
        return max(max(float((a.weight - b.weight).abs().max()),
                       float((a.bias - b.bias).abs().max()))
                   for a, b in zip(mine.layers, linears(theirs), strict=True))

    def critic(mine: Any, theirs: Any) -> float:
        return max(max(float((mine.weights[layer][k] - b.weight.t()).abs().max()),
                       float((mine.biases[layer][k, 0] - b.bias).abs().max()))
                   for k, q in enumerate(theirs.q_networks)
                   for layer, b in enumerate(linears(q)))

    with torch.no_grad():
        return {"actor": actor(ours.actor, sb.actor.mu),
                "actor_target": actor(ours.actor_target, sb.actor_target.mu),
                "critic": critic(ours.critic, sb.critic),
                "critic_target": critic(ours.critic_target, sb.critic_target)}


def compare(env_id: str, updates: int, loss_factor: float, seed: int) -> list[dict[str, float]]:
    import gymnasium as gym
    from stable_baselines3 import TD3
    from stable_baselines3.common.type_aliases import ReplayBufferSamples

    from bench.mujoco_learners import HP
    from service import RunConfig
    from service.learner import ActionCodec, make_learner
    from service.replay import Batch

    torch.set_num_threads(1)
    hp = HP["td3"]
    n = hp["batch_size"]
    env = gym.make(env_id)
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    sb = TD3("MlpPolicy", env, learning_rate=hp["lr"], batch_size=n, tau=hp["tau"],
             gamma=hp["gamma"], policy_delay=hp["policy_delay"], learning_starts=0,
             target_policy_noise=0.0, target_noise_clip=hp["noise_clip"], device="cpu",
             seed=seed, policy_kwargs={"net_arch": list(hp["hidden"])})
    sb._setup_learn(updates, None)
    config = RunConfig(env_id=env_id, seed=seed, algo="td3", lr=hp["lr"], batch_size=n,
                       tau=hp["tau"], gamma=hp["gamma"], policy_delay=hp["policy_delay"],
                       learning_starts=0, hidden_sizes=hp["hidden"], target_noise=0.0,
                       noise_clip=hp["noise_clip"])
    codec = ActionCodec.for_space(env.action_space, config.action_bins)
    with td3_critic_loss_times(loss_factor):
        ours = make_learner(config, obs_dim, codec, torch.Generator().manual_seed(seed))
        copy_sb3_weights(ours, sb)
        rng = np.random.default_rng(seed)
        rows = []
        for _ in range(updates):
            obs = rng.standard_normal((n, obs_dim)).astype(np.float32)
            next_obs = obs + OBS_NOISE * rng.standard_normal((n, obs_dim)).astype(np.float32)
            batch = Batch(obs, rng.uniform(-1, 1, (n, act_dim)).astype(np.float32),
                          rng.standard_normal(n).astype(np.float32), next_obs,
                          rng.random(n) < 0.05)
            samples = ReplayBufferSamples(
                torch.from_numpy(batch.obs), torch.from_numpy(batch.action),
                torch.from_numpy(batch.next_obs),
                torch.from_numpy(batch.terminated.astype(np.float32)).unsqueeze(1),
                torch.from_numpy(batch.reward).unsqueeze(1))
            sb.replay_buffer.sample = lambda _n, env=None, s=samples: s  # type: ignore[method-assign]
            sb.train(gradient_steps=1, batch_size=n)
            ours.update(batch)
            rows.append(differences(ours, sb))
        return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--env", default="HalfCheetah-v5")
    parser.add_argument("--updates", type=int, default=6)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    report = {}
    print(f"{'critic loss':<22} {'update':>6} {'actor':>10} {'critic':>10} "
          f"{'actor_tgt':>10} {'critic_tgt':>10}")
    for name, factor in (("simguard's (0.5 sum)", 1.0), ("x2 (SB3's TD3: sum)", 2.0)):
        rows = compare(args.env, args.updates, factor, args.seed)
        report[name] = rows
        for i, r in enumerate(rows, 1):
            print(f"{name:<22} {i:>6} {r['actor']:>10.2e} {r['critic']:>10.2e} "
                  f"{r['actor_target']:>10.2e} {r['critic_target']:>10.2e}")
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
