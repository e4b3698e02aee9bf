"""The learning state: what a checkpoint holds, a restore brings back and the digest covers.

One owner for the learner (networks, optimizer, target), the replay memory, the counters, the
generators, the episode bookkeeping and the reseed pending for the next episode. The step loop
(service/run.py), the restore engine (service/restore/apply.py) and reopening
(service/resume.py) change it only through the methods here; nobody assigns its fields.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch

from service import checkpoint
from service.config import RunConfig
from service.learner import ActionCodec, make_learner
from service.priorities import SumTree
from service.replay import Arrays, ReplayMemory
from service.restore.plan import RestorePlan
from service.state import LATEST_DIGEST, Counters, Generators, digest


class LearningState:
    def __init__(self, config: RunConfig, obs_shape: tuple[int, ...],
                 codec: ActionCodec) -> None:
        self._block_size = config.block_size
        self.gens = Generators(config.seed)
        self.learner = make_learner(config, int(np.prod(obs_shape)), codec, self.gens.torch)
        tree = SumTree(config.replay_capacity, config.per_alpha, config.per_beta,
                       config.per_beta_frames, config.per_eps) if config.prioritized else None
        self.replay = ReplayMemory(config.replay_capacity, tuple(obs_shape), codec.dims,
                                   config.block_size, self.learner.action_dtype, tree)
        self._digest_version = LATEST_DIGEST  # a reopened run keeps its checkpoints' version
        self._counters = Counters()
        self._episode = checkpoint.EpisodeState()
        self._pending_reseed: int | None = None

    # --- read -------------------------------------------------------------------------------

    @property
    def counters(self) -> Counters:
        """A copy: changes go through the methods below."""
        return Counters(**self._counters.to_dict())

    @property
    def frame(self) -> int:
        return self._counters.frame

    @property
    def episode_id(self) -> int:
        return self._counters.episode

    @property
    def epsilon_step(self) -> int:
        return self._counters.epsilon_step

    @property
    def episode(self) -> checkpoint.EpisodeState:
        """A copy of the current episode's bookkeeping."""
        e = self._episode
        return checkpoint.EpisodeState(e.needs_reset, e.episode_return, e.length, e.quarantining)

    @property
    def needs_reset(self) -> bool:
        return self._episode.needs_reset

    @property
    def quarantining(self) -> bool:
        return self._episode.quarantining

    @property
    def pending_reseed(self) -> int | None:
        return self._pending_reseed

    def digest(self, cached: bool = False) -> str:
        return digest(self.learner, self._counters, self.gens, self.replay, cached=cached,
                      version=self._digest_version)

    def capture(self, physics: np.ndarray, obs: np.ndarray | None
                ) -> tuple[dict[str, torch.Tensor], dict[str, object]]:
        """A checkpoint's tensors and metadata (service/checkpoint.py lists them)."""
        return checkpoint.capture(self.learner, self._counters, self.gens, self.replay,
                                  self._episode, physics, obs, self._digest_version)

    # --- the step loop ----------------------------------------------------------------------

    def begin_episode(self) -> int:
        """Open the next episode (after a restore, with the new exploration seed first);
        returns the env's reset seed."""
        if self._pending_reseed is not None:
            self.gens.reseed_acting(self._pending_reseed)
            self._pending_reseed = None
        seed = int(self.gens.env.integers(2**31))
        self._counters.episode += 1
        self._episode = checkpoint.EpisodeState(needs_reset=False)
        return seed

    def count_action(self) -> None:
        self._counters.epsilon_step += 1

    def count_frame(self, reward: float | None) -> None:
        """One frame collected in the current episode (`reward` None: not finite)."""
        if reward is not None:
            self._episode.episode_return += reward
        self._episode.length += 1
        self._counters.frame += 1

    def count_dead_end(self) -> None:
        """The dead end stored in place of a glitch after a rollback takes its frame."""
        self._counters.frame += 1

    def quarantine_episode(self) -> None:
        self._episode.quarantining = True

    def end_episode(self) -> tuple[float, int]:
        """(return, length) of the episode that just ended; the next step resets."""
        self._episode.needs_reset = True
        return self._episode.episode_return, self._episode.length

    def rewind_learner(self, tensors: dict[str, torch.Tensor],
                       meta: Mapping[str, object]) -> None:
        """What the learner learned (networks, target, optimizer, update count) as a
        checkpoint holds it; the replay memory, counters, episode and generators stay."""
        self.learner.load_tensors(
            {k: v for k, v in tensors.items() if k.startswith(checkpoint.LEARNER_PREFIXES)},
            int(meta["updates"]))  # type: ignore[call-overload]

    def repair_dead_ends(self, seqs: list[int]) -> None:
        """Glitched transitions still in the replay memory become dead ends (the weights,
        counters and generators are kept)."""
        self.replay.mark_dead_ends(seqs)

    # --- restore and reopen -----------------------------------------------------------------

    def apply_restore(self, plan: RestorePlan, blocks: Mapping[int, Arrays],
                      loaded_files: tuple[dict[str, torch.Tensor], dict[str, object]] | None,
                      weights: dict[str, torch.Tensor] | None, reseed: int,
                      new_episode: bool) -> checkpoint.Loaded | None:
        """Put the state the plan describes in place (every input already read, so nothing
        here can fail on a file). Returns the loaded checkpoint (exact mode) for the caller
        to continue its episode when `new_episode` is False."""
        b, replay = self._block_size, self.replay
        for j, arr in blocks.items():
            lo = (j - 1) * b
            s_lo, s_hi = max(lo, plan.from_blocks[0]), min(lo + b, plan.from_blocks[1])
            if s_lo < s_hi:
                replay.write(s_lo, {k: v[s_lo - lo : s_hi - lo] for k, v in arr.items()})
        loaded = None
        if loaded_files is not None:
            loaded = checkpoint.load(*loaded_files, self.learner, self.gens)
            t_lo, t_hi = plan.from_tail
            if t_lo < t_hi:
                off = t_lo - loaded.tail_lo
                replay.write(t_lo, {k: v[off : off + t_hi - t_lo]
                                    for k, v in loaded.tail.items()})
            self._counters, self._episode = loaded.counters, loaded.episode
        if weights is not None:
            self.learner.load_policy(weights)
        replay.set_extent(plan.replay_lo, plan.replay_hi)
        if loaded is not None and loaded.priorities is not None:
            replay.load_priorities(*loaded.priorities)
        self._counters.frame = plan.frame_after
        if loaded is not None and not new_episode:
            # the checkpoint's episode goes on (the caller puts the env back), if it can
            self._pending_reseed = None
            if loaded.obs is None or loaded.episode.needs_reset:
                self._episode.needs_reset = True
        else:
            self._episode = checkpoint.EpisodeState(needs_reset=True)
            self._pending_reseed = reseed
        return loaded

    def blocks_to_reopen(self, meta: Mapping[str, object], start: int) -> range:
        """The evicted blocks a checkpoint needs besides its own tail."""
        tail_lo = int(meta["replay"]["tail_lo"])  # type: ignore[index]
        return range(start // self._block_size + 1, tail_lo // self._block_size + 1)

    def reopen(self, tensors: dict[str, torch.Tensor], meta: dict[str, object], start: int,
               added: int, blocks: Mapping[int, Arrays], pending_reseed: int | None) -> None:
        """Load a checkpoint into this freshly built state: learner and generators, the
        replay memory from `blocks` (blocks_to_reopen, read by the caller) and its own tail,
        counters; a fresh episode begins next (the env process is new)."""
        loaded = checkpoint.load(tensors, meta, self.learner, self.gens)
        b = self._block_size
        for j, arrays in sorted(blocks.items()):
            lo = max(start, (j - 1) * b)
            self.replay.write(lo, {k: v[lo - (j - 1) * b:] for k, v in arrays.items()})
        self.replay.write(loaded.tail_lo, loaded.tail)
        self.replay.set_extent(start, added)
        if loaded.priorities is not None:
            self.replay.load_priorities(*loaded.priorities)
        self._digest_version = loaded.digest_version
        self._counters = loaded.counters
        self._episode = loaded.episode
        self._episode.needs_reset = True
        self._pending_reseed = pending_reseed
