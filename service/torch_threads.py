"""The process's torch thread count, set by `Run` (the one place that decides it), and the
daemon's automatic choice of it.

torch starts with one intra-op thread per core. The DQN family's networks are small, so those
threads mostly spin and wait on each other, and on a machine that is busy with anything else
(other runs, the API) they make training many times slower; one thread is the fastest. SAC's
and TD3's native update (service/learner/native) runs its twin critics one per thread and
gives the same bits on any thread count, and on two threads trains rl-zoo's networks 1.3-1.6x
faster than on one (bench/mujoco_learners.py `speed --threads 2`): an automatic count (the
daemon's `torch_threads` unset, `simguard train` without `--threads`) gives it two while the
cores allow."""

from __future__ import annotations

import os

from service.errors import InvalidValue

DEFAULT_TORCH_THREADS = 1
# the twin critics one per thread: more threads than members were not measured to help
AUTO_MAX_THREADS = 2


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity, not the machine's count)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def set_torch_threads(n: int) -> None:
    """Process-wide (torch has no per-model setting): the last Run built decides."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InvalidValue("torch_threads", n, "must be an integer >= 1")
    import torch

    if torch.get_num_threads() != n:
        torch.set_num_threads(n)


def thread_budget(cpus: float, training: int) -> int:
    """The threads each of `training` runs that share `cpus` CPUs may use: an equal share,
    at most AUTO_MAX_THREADS, at least one."""
    return max(1, min(AUTO_MAX_THREADS, int(cpus) // max(1, training)))


class AutoThreads:
    """The torch thread count of a process that trains one run: `fixed`, or automatic
    (`fixed` None) within a budget that its owner may move (the daemon, as runs start and
    stop). Automatic starts at one and follows the update that runs: it changes at the first
    update and with the budget, which is safe mid-run for the native update only, whose bits do
    not follow the thread count."""

    def __init__(self, fixed: int | None, budget: int = 1) -> None:
        self.fixed, self.budget = fixed, budget
        self.threads = DEFAULT_TORCH_THREADS if fixed is None else fixed

    def set_budget(self, budget: int) -> None:
        self.budget = budget

    def fit(self, update_impl: str) -> bool:
        """Set the count the update and the budget call for; whether it changed."""
        if self.fixed is not None:
            return False
        from service.learner.native import same_bits_on_any_count

        # the budget for the native update, whose bits do not follow the thread count (so a
        # run's numerics do not depend on what else trains); one for the DQN family, the Python
        # update and an update not yet chosen (`pending`, before the first)
        native = update_impl == "native" and same_bits_on_any_count()
        want = self.budget if native else 1
        if want == self.threads:
            return False
        set_torch_threads(want)
        self.threads = want
        return True
