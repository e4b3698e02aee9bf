"""The learning state's non-tensor parts (counters, generators) and its digest.

The digest is a SHA-256 over a canonical encoding of the whole learning state: every tensor of
the learner (online, target, optimizer) by sorted name with dtype and shape, the counters and
generator states as sorted JSON, then the replay memory's extent and contents oldest first
(one SHA-256 per block-aligned piece, so whole blocks' hashes can be cached). The env's
physics state is not part of it: a restore starts a fresh episode by default.

Version 2 (every run created since) also covers the replay memory's format (the block format
version, each field's dtype and shape, whether it is prioritized) and, when prioritized, every
slot's priority and the running maximum. Version 1 is the encoding before that (DQN family,
int64 actions, no priorities); a run whose checkpoints carry no digest version keeps it, so
its recorded digests still verify.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch

from service.errors import InvalidValue
from service.learner import Learner
from service.replay import ReplayMemory
from service.storage.codec import BLOCK_FORMAT

DIGEST_VERSION = b"simguard-digest-v1"
DIGEST_V2 = b"simguard-digest-v2"
LATEST_DIGEST = 2


@dataclass
class Counters:
    frame: int = 0  # the next frame to collect
    episode: int = -1  # id of the current episode (-1 before the first)
    epsilon_step: int = 0

    def to_dict(self) -> dict[str, int]:
        return asdict(self)


class Generators:
    """Every random source of a run, seeded explicitly: exploration, replay sampling, env
    episode seeds (numpy), and network initialisation (torch)."""

    def __init__(self, seed: int) -> None:
        root = np.random.SeedSequence(seed)
        explore, sample, env, init = root.spawn(4)
        self.explore = np.random.default_rng(explore)
        self.sample = np.random.default_rng(sample)
        self.env = np.random.default_rng(env)
        self.torch = torch.Generator().manual_seed(int(init.generate_state(1, np.uint64)[0] >> 1))

    def reseed_acting(self, seed: int) -> None:
        """After a restore: new exploration and new episodes, so the glitch is not replayed."""
        explore, env = np.random.SeedSequence(seed).spawn(2)
        self.explore = np.random.default_rng(explore)
        self.env = np.random.default_rng(env)

    def states(self) -> dict[str, Any]:
        return {"explore": self.explore.bit_generator.state,
                "sample": self.sample.bit_generator.state,
                "env": self.env.bit_generator.state}

    def torch_state(self) -> torch.Tensor:
        return self.torch.get_state()

    def load(self, states: dict[str, Any], torch_state: torch.Tensor) -> None:
        self.explore.bit_generator.state = states["explore"]
        self.sample.bit_generator.state = states["sample"]
        self.env.bit_generator.state = states["env"]
        self.torch.set_state(torch_state)


def digest(learner: Learner, counters: Counters, gens: Generators, replay: ReplayMemory,
           cached: bool = False, version: int = LATEST_DIGEST) -> str:
    """`cached=True` reuses the replay memory's block hashes (checkpoints, every block);
    the default recomputes everything from the live state."""
    if version == 1:
        if replay.priorities is not None or replay.action_dtype != np.int64:
            raise InvalidValue("digest version", 1,
                               "cannot describe float actions or priorities")
        h = hashlib.sha256(DIGEST_VERSION)
    elif version == 2:
        h = hashlib.sha256(DIGEST_V2)
        h.update(json.dumps({"block_format": BLOCK_FORMAT, **replay.layout()},
                            sort_keys=True).encode())
    else:
        raise InvalidValue("digest version", version, f"known: 1, {LATEST_DIGEST}")
    tensors = learner.tensors()
    for name in sorted(tensors):
        t = tensors[name]
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}".encode())
        h.update(t.contiguous().numpy().tobytes())
    scalars = {"counters": counters.to_dict(), "generators": gens.states(),
               "updates": learner.updates}
    h.update(json.dumps(scalars, sort_keys=True).encode())
    h.update(gens.torch_state().numpy().tobytes())
    replay.hash_into(h, cached=cached)
    if replay.priorities is not None:
        replay.priorities.hash_into(h)
    return h.hexdigest()
