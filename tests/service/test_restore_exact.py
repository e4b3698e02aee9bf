"""Exact mode, property-based: after any sequence of training, restores and reopens, a restore
brings back exactly the digest and replay frames recorded at the chosen restore point: the
newest checkpoint at or before the target, or the live state when the target is `now`.

The machine runs for every learner: the DQN family (drawn per example), Noisy Dueling DQN,
Double DQN with prioritized replay (the digest covers the priorities, so they come back bit for
bit), and SAC and TD3 on Pendulum-v1 (Box actions stored as floats), TD3 with priorities.

Part of the storage contract: the machine of the DQN family runs on each store (embedded, and
PostgreSQL when a server is given: tests/service/store_support.py)."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import Any, ClassVar

import pytest
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.stateful import (
    RuleBasedStateMachine,
    initialize,
    invariant,
    rule,
    run_state_machine_as_test,
)
from service_support import small_config
from store_support import STORE_KINDS, forget_store, new_store, server_url

from detectors import Violation
from service import Run

BLOCK = 100


class ExactRestore(RuleBasedStateMachine):
    learner: ClassVar[dict[str, Any]] = {}  # overrides the drawn algo when set
    store_kind: ClassVar[str] = "embedded"

    @initialize(seed=st.integers(0, 3), algo=st.sampled_from(["dqn", "double_dqn",
                                                               "dueling_dqn"]))
    def create(self, seed: int, algo: str) -> None:
        self.dir = Path(tempfile.mkdtemp(prefix="simguard-exact-"))
        self.where = new_store(self.store_kind, self.dir)
        # capacity 300: restores reach back past what the ring still holds
        # glitch_terminal=False: a late violation's restore then leaves exactly the checkpoint
        learner = {"algo": algo, **self.learner}
        self.run = Run.create(small_config(seed=seed, replay_capacity=300, block_size=BLOCK,
                                           glitch_terminal=False, **learner), self.where)
        self.seen: dict[int, tuple[str, list[int]]] = {0: self._now()}

    def _now(self) -> tuple[str, list[int]]:
        return self.run.digest(), self.run.replay_frames()

    @rule(blocks=st.integers(1, 4), extra=st.integers(0, 99))
    def train(self, blocks: int, extra: int) -> None:
        for _ in range(blocks):
            self.run.step(BLOCK - self.run.frame % BLOCK)  # to the next checkpoint
            self.seen[self.run.frame] = self._now()
        self.run.step(extra)

    @rule(data=st.data())
    def restore(self, data: st.DataObject) -> None:
        target = data.draw(st.integers(self.run.oldest_restorable_frame(), self.run.frame))
        if target == self.run.frame:  # nothing from F on entered the learning state
            before = self._now()
            report = self.run.restore(target)
            assert report.checkpoint_frame is None and report.frames_discarded == 0
            assert report.weights_source == "live"
            assert self.run.frame == target and self._now() == before
            return
        expected_c = max(f for f in self.seen if f <= target)
        report = self.run.restore(target)
        assert report.checkpoint_frame == expected_c
        assert self.run.frame == expected_c
        assert self._now() == self.seen[expected_c]
        # history after c is gone: a later restore cannot land there
        self.seen = {f: v for f, v in self.seen.items() if f <= expected_c}

    @rule(data=st.data())
    def late_violation(self, data: st.DataObject) -> None:
        """A violation of a past frame reported now (deferred detection): back to the newest
        checkpoint at or before it, whatever the learner did since."""
        if self.run.frame == self.run.oldest_restorable_frame():
            return
        frame = data.draw(st.integers(self.run.oldest_restorable_frame(), self.run.frame - 1))
        expected_c = max(f for f in self.seen if f <= frame)
        restores = len(self.run.restores())
        self.run._late_violation(frame, (Violation("energy", frame, 2.0, "late"),))
        assert self.run.frame == expected_c
        assert self._now() == self.seen[expected_c]
        report = self.run.restores()[-1]
        assert len(self.run.restores()) == restores + 1
        assert report.reason == "late violation" and report.checkpoint_frame == expected_c
        self.seen = {f: v for f, v in self.seen.items() if f <= expected_c}

    @rule(data=st.data())
    def paper_restore(self, data: st.DataObject) -> None:
        """A paper restore in between: its result becomes a checkpoint at the target."""
        target = data.draw(st.integers(self.run.oldest_restorable_frame(), self.run.frame))
        self.run.restore(target, mode="paper")
        assert self.run.frame == target and self.run.checkpoints()[-1].frame == target
        self.seen = {f: v for f, v in self.seen.items() if f < target}
        self.seen[target] = self._now()

    @rule()
    def reopen(self) -> None:
        before = self._now()
        frame = self.run.frame
        self.run.close()
        self.run = Run.open(self.where, self.run.id)
        assert self.run.frame == frame and self._now() == before
        self.seen[frame] = before

    @invariant()
    def checkpoints_carry_recorded_digests(self) -> None:
        if hasattr(self, "run"):
            for c in self.run.checkpoints():
                if c.frame in self.seen:
                    assert c.digest == self.seen[c.frame][0]

    def teardown(self) -> None:
        if hasattr(self, "run"):
            self.run.close()
            shutil.rmtree(self.dir, ignore_errors=True)
            forget_store(self.where)



@pytest.mark.parametrize("store_kind", STORE_KINDS)
def test_exact_restore(store_kind: str) -> None:
    if store_kind == "postgres":
        server_url()  # skips, saying why, without a server
    machine = type(f"ExactRestore_{store_kind}", (ExactRestore,), {"store_kind": store_kind})
    run_state_machine_as_test(machine, settings=settings(
        max_examples=12, stateful_step_count=8, deadline=None,
        suppress_health_check=[HealthCheck.too_slow]))


# Box actions: Pendulum-v1 (no MuJoCo, so no guard: the restores are what is tested here)
PENDULUM = {"env_id": "Pendulum-v1", "learning_starts": 50}
LEARNERS: dict[str, dict[str, Any]] = {
    "noisy_dueling": {"algo": "dueling_dqn", "noisy": True, "epsilon_end": 0.0,
                      "epsilon_start": 0.0},
    "double_dqn_per": {"algo": "double_dqn", "prioritized": True},
    "sac": {**PENDULUM, "algo": "sac"},
    "td3_per": {**PENDULUM, "algo": "td3", "prioritized": True, "policy_delay": 3},
    "sac_fixed_alpha_per": {**PENDULUM, "algo": "sac", "ent_coef": 0.1, "prioritized": True},
}


def _machine(name: str, overrides: dict[str, Any]) -> type[ExactRestore]:
    machine = type(f"ExactRestore_{name}", (ExactRestore,), {"learner": overrides})
    machine.TestCase.settings = settings(
        max_examples=5, stateful_step_count=8, deadline=None,
        suppress_health_check=[HealthCheck.too_slow])
    return machine


for _name, _overrides in LEARNERS.items():
    globals()[f"test_exact_restore_{_name}"] = _machine(_name, _overrides).TestCase
