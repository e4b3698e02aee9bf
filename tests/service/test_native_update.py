"""SAC's and TD3's native update (service/learner/native) against their Python update, the
reference: the same losses, |TD| errors and every checkpoint tensor, to float rounding."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch
from service_support import small_config

from service.learner import ActionCodec, SACLearner, TD3Learner, native
from service.replay import Batch

NATIVE = native.load()
needs_native = pytest.mark.skipif(isinstance(NATIVE, str), reason=str(NATIVE))
OBS, ACT = 11, 3


def learner(algo: str, native_update: bool, obs: int = OBS, act: int = ACT,
            **overrides: object) -> SACLearner | TD3Learner:
    cfg = small_config(**{"algo": algo, "env_id": "Pendulum-v1", "hidden_sizes": (64, 48),
                          "batch_size": 32, **overrides})
    codec = ActionCodec.for_space(gym.spaces.Box(-2.0, 2.0, (act,), np.float32), 5)
    cls = SACLearner if algo == "sac" else TD3Learner
    return cls(cfg, obs, codec, torch.Generator().manual_seed(4), native_update=native_update)


def pair(algo: str, **overrides: object) -> tuple[SACLearner | TD3Learner, ...]:
    """The Python update's learner and the native one's, from the same weights."""
    return tuple(learner(algo, flag, **overrides) for flag in (False, True))


def batches(n: int, weighted: bool, size: int = 32, obs: int = OBS, act: int = ACT
            ) -> list[Batch]:
    rng = np.random.default_rng(7)
    out = []
    for _ in range(n):
        weights = rng.uniform(0.1, 1.0, size).astype(np.float32) if weighted else None
        out.append(Batch(rng.normal(size=(size, obs)).astype(np.float32),
                         rng.uniform(-1, 1, (size, act)).astype(np.float32),
                         rng.normal(size=size).astype(np.float32),
                         rng.normal(size=(size, obs)).astype(np.float32),
                         rng.random(size) < 0.1, weights=weights,
                         slots=np.arange(size) if weighted else None))
    return out


@needs_native
@pytest.mark.parametrize("weighted", [False, True], ids=["uniform", "prioritized"])
@pytest.mark.parametrize(("algo", "overrides"), [
    ("sac", {}), ("sac", {"ent_coef": 0.2}), ("td3", {}), ("td3", {"policy_delay": 3})])
def test_the_native_update_is_the_python_one(algo: str, overrides: dict[str, object],
                                             weighted: bool) -> None:
    python, fast = pair(algo, lr=3e-3, **overrides)
    assert (python.backend.name, fast.backend.name) == ("python", "pending")
    for batch in batches(40, weighted):
        a, b = python.update(batch), fast.update(batch)
        assert b.loss == pytest.approx(a.loss, rel=1e-4, abs=1e-6)
        if weighted:
            assert b.td_abs is not None and a.td_abs is not None
            assert b.td_abs.dtype == a.td_abs.dtype == np.float32
            np.testing.assert_allclose(b.td_abs, a.td_abs, rtol=1e-4, atol=1e-5)
        else:
            assert a.td_abs is None and b.td_abs is None
    assert fast.updates == python.updates == 40
    assert fast.backend.name == "native" and fast.backend.reason == ""
    ours, ref = fast.tensors(), python.tensors()
    assert ours.keys() == ref.keys()
    for key, value in ref.items():  # seen: at most 1.5e-6 of a tensor's largest magnitude
        scale = float(value.abs().max())
        torch.testing.assert_close(ours[key], value, rtol=1e-4, atol=1e-4 * scale, msg=key)
    # and it learned: 40 updates moved every network
    start = pair(algo, lr=3e-3, **overrides)[0].tensors()
    moved = {k.split(".")[1] for k, v in ours.items()
             if k.startswith("online.") and not torch.equal(v, start[k])}
    assert {"actor", "critic", "critic_target"} <= moved


@needs_native
@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_a_restored_native_learner_goes_on_bit_for_bit(algo: str) -> None:
    _, fast = pair(algo)
    data = batches(6, weighted=False)
    for batch in data[:3]:
        fast.update(batch)
    _, twin = pair(algo)
    twin.load_tensors(fast.tensors(), fast.updates)
    twin.generator.set_state(fast.generator.get_state())
    for batch in data[3:]:
        assert twin.update(batch) == fast.update(batch)
    assert all(torch.equal(v, twin.tensors()[k]) for k, v in fast.tensors().items())


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_a_learner_copies_after_it_resolved_its_update(algo: str) -> None:
    _, fast = pair(algo)
    data = batches(4, weighted=False)
    fast.update(data[0])
    twin = copy.deepcopy(fast)
    assert twin.backend.name == "pending"  # a module does not copy: resolved again
    for batch in data[1:]:
        assert twin.update(batch) == fast.update(batch)
    assert twin.backend.name == fast.backend.name


def test_without_a_compiler_the_reason_is_given_and_python_runs(
        tmp_path: object, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SIMGUARD_NATIVE_DIR", str(tmp_path))  # nothing built there
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.delenv("CXX", raising=False)
    reason = native.load.__wrapped__()
    assert isinstance(reason, str) and "no C++ compiler" in reason and "update.cpp" in reason
    python, _ = pair("td3")
    python.update(batches(1, weighted=False)[0])
    assert python.backend.name == "python" and python.backend.reason == "native_update=False"


@needs_native
def test_a_build_in_the_cache_needs_no_compiler(monkeypatch: pytest.MonkeyPatch) -> None:
    assert native.built_path().exists()
    monkeypatch.setenv("PATH", "")
    monkeypatch.delenv("CXX", raising=False)
    found = native.load.__wrapped__()
    assert not isinstance(found, str), found
    assert callable(found.td3_update) and callable(found.sac_update)


@needs_native
def test_the_build_runs_the_twin_critics_one_per_thread() -> None:
    # without OpenMP in the build, at::parallel_for is serial and two threads gain nothing there
    assert not isinstance(NATIVE, str) and NATIVE.parallel_members() is True


@needs_native
def test_the_build_holds_narrow_products_to_one_thread() -> None:
    # the torch this project pins bundles MKL, whose thread-local count update.cpp sets
    assert not isinstance(NATIVE, str) and NATIVE.thread_count_invariant() is True


@needs_native
@pytest.mark.usefixtures("restore_torch_threads")
@pytest.mark.parametrize(("algo", "hidden", "batch_size", "obs", "act"), [
    ("td3", (400, 300), 256, 11, 3),  # rl-zoo's TD3 on Hopper
    ("sac", (256, 256), 256, 11, 3),  # rl-zoo's SAC on Hopper
    ("sac", (256, 256), 256, 348, 17),  # Humanoid's widths
    ("td3", (256, 256, 128), 512, 67, 21),  # three layers, a wide batch
    ("sac", (32,), 48, 5, 1),
], ids=["td3-hopper", "sac-hopper", "sac-humanoid", "td3-3layers", "sac-tiny"])
def test_every_thread_count_gives_the_same_bits(algo: str, hidden: tuple[int, ...],
                                                batch_size: int, obs: int, act: int) -> None:
    """The critics one per thread, the wide products split across threads, the narrow ones
    (and beyond two threads the batch sums) on one: the losses and every checkpoint tensor
    the same bits at one to four threads, so a run's numerics do not follow its thread count
    (without the narrow products held to one thread, two threads differed by 3e-5 on
    rl-zoo's TD3)."""
    data = batches(8, True, batch_size, obs, act)
    runs = {}
    for threads in (1, 2, 3, 4):
        torch.set_num_threads(threads)
        fast = learner(algo, True, obs, act, hidden_sizes=hidden, batch_size=batch_size,
                       lr=3e-3)
        losses = [fast.update(batch).loss for batch in data]
        assert fast.backend.name == "native"
        runs[threads] = (losses, fast.tensors())
    one_losses, one = runs[1]
    for threads, (losses, tensors) in runs.items():
        assert losses == one_losses, threads
        differing = [k for k, v in one.items() if not torch.equal(tensors[k], v)]
        assert differing == [], (threads, differing)
