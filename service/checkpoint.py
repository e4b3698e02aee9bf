"""What a checkpoint holds, written out (like SB3's list of saved attributes):

tensors: `online.*`, `target.*` (network weights), `optim.*` (Adam moments and steps),
`gen.torch` (the init generator), `tail.*` (replay transitions since the last complete block:
the blocks hold the rest), `env.physics` (MuJoCo mj_getState integration state) and `env.obs`.
metadata (JSON): counters (frame, episode, epsilon step), learner update count, numpy generator
states (exploration, replay sampling, episode seeds), replay extent, episode bookkeeping.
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
            episode: EpisodeState, physics: np.ndarray,
            obs: np.ndarray | None) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    b = replay.block_size
    tail_lo = max(replay.start, (replay.added // b) * b)
    tensors = learner.tensors()
    tensors["gen.torch"] = gens.torch_state()
    for k, v in replay.export(tail_lo, replay.added).items():
        tensors[f"tail.{k}"] = torch.from_numpy(np.ascontiguousarray(v))
    tensors["env.physics"] = torch.from_numpy(physics.copy())
    if obs is not None:
        tensors["env.obs"] = torch.from_numpy(np.asarray(obs, np.float32).copy())
    meta = {"counters": counters.to_dict(), "updates": learner.updates,
            "generators": gens.states(), "episode": episode.to_dict(),
            "replay": {"start": replay.start, "added": replay.added, "tail_lo": tail_lo}}
    return tensors, meta


@dataclass
class Loaded:
    counters: Counters
    episode: EpisodeState
    tail_lo: int
    tail: dict[str, np.ndarray]
    physics: np.ndarray
    obs: np.ndarray | None


def load(tensors: dict[str, torch.Tensor], meta: dict[str, Any], learner: Learner,
         gens: Generators) -> Loaded:
    """Put the learner and generators back; return the rest for the caller to place."""
    learner.load_tensors({k: v for k, v in tensors.items() if k.startswith(LEARNER_PREFIXES)},
                         int(meta["updates"]))
    gens.load(meta["generators"], tensors["gen.torch"])
    ep = meta["episode"]
    obs = tensors.get("env.obs")
    return Loaded(
        counters=Counters(**meta["counters"]),
        episode=EpisodeState(ep["needs_reset"], ep["return"], ep["length"], ep["quarantining"]),
        tail_lo=int(meta["replay"]["tail_lo"]),
        tail={k[5:]: v.numpy() for k, v in tensors.items() if k.startswith("tail.")},
        physics=tensors["env.physics"].numpy(),
        obs=None if obs is None else obs.numpy())
