"""What a checkpoint holds, written out (like SB3's list of saved attributes):

tensors: `online.*`, `target.*` (network weights), `optim.*` (Adam moments and steps),
`gen.torch` (the init generator), `tail.*` (replay transitions since the last complete block:
the blocks hold the rest), `env.physics` (MuJoCo mj_getState integration state) and `env.obs`;
with prioritized replay `replay.priorities` (every slot's p ** alpha, float64).
metadata (JSON): counters (frame, episode, epsilon step), learner update count, numpy generator
states (exploration, replay sampling, episode seeds), replay extent (and the running maximum
priority), episode bookkeeping, the digest version the checkpoint's digest was computed with.

The learner's tensors are named by its algorithm (service/learner/base.py): `online.*` holds
every network and learned scalar (for SAC: actor, critics, target critics, log alpha).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from service.learner import Learner
from service.replay import ReplayMemory
from service.state import Counters, Generators

LEARNER_PREFIXES = ("online.", "target.", "optim.")
PRIORITIES = "replay.priorities"


@dataclass
class EpisodeState:
    needs_reset: bool = True
    episode_return: float = 0.0
    length: int = 0
    quarantining: bool = False  # on_violation=quarantine: rest of this episode is kept out

    def to_dict(self) -> dict[str, Any]:
        return {"needs_reset": self.needs_reset, "return": self.episode_return,
                "length": self.length, "quarantining": self.quarantining}


def capture(learner: Learner, counters: Counters, gens: Generators, replay: ReplayMemory,
            episode: EpisodeState, physics: np.ndarray, obs: np.ndarray | None,
            digest_version: int = 1) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    b = replay.block_size
    tail_lo = max(replay.start, (replay.added // b) * b)
    tensors = learner.tensors()
    tensors["gen.torch"] = gens.torch_state()
    for k, v in replay.export(tail_lo, replay.added).items():
        tensors[f"tail.{k}"] = torch.from_numpy(np.ascontiguousarray(v))
    tensors["env.physics"] = torch.from_numpy(physics.copy())
    if obs is not None:
        tensors["env.obs"] = torch.from_numpy(np.asarray(obs, np.float32).copy())
    extent: dict[str, Any] = {"start": replay.start, "added": replay.added, "tail_lo": tail_lo}
    if replay.priorities is not None:
        tensors[PRIORITIES] = torch.from_numpy(replay.priorities.leaves())
        extent["max_priority"] = replay.priorities.max_priority
    meta = {"counters": counters.to_dict(), "updates": learner.updates,
            "generators": gens.states(), "episode": episode.to_dict(), "replay": extent}
    if digest_version != 1:  # absent: version 1, as checkpoints written before versions
        meta["digest_version"] = digest_version
    return tensors, meta


@dataclass
class Loaded:
    counters: Counters
    episode: EpisodeState
    tail_lo: int
    tail: dict[str, np.ndarray]
    physics: np.ndarray
    obs: np.ndarray | None
    priorities: tuple[np.ndarray, float] | None = None  # (leaves, max priority)
    digest_version: int = 1


def load(tensors: dict[str, torch.Tensor], meta: dict[str, Any], learner: Learner,
         gens: Generators) -> Loaded:
    """Put the learner and generators back; return the rest for the caller to place."""
    learner.load_tensors({k: v for k, v in tensors.items() if k.startswith(LEARNER_PREFIXES)},
                         int(meta["updates"]))
    gens.load(meta["generators"], tensors["gen.torch"])
    ep = meta["episode"]
    obs = tensors.get("env.obs")
    prio = tensors.get(PRIORITIES)
    return Loaded(
        counters=Counters(**meta["counters"]),
        episode=EpisodeState(ep["needs_reset"], ep["return"], ep["length"], ep["quarantining"]),
        tail_lo=int(meta["replay"]["tail_lo"]),
        tail={k[5:]: v.numpy() for k, v in tensors.items() if k.startswith("tail.")},
        physics=tensors["env.physics"].numpy(),
        obs=None if obs is None else obs.numpy(),
        priorities=None if prio is None else (prio.numpy(),
                                              float(meta["replay"]["max_priority"])),
        digest_version=int(meta.get("digest_version", 1)))
