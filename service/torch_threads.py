"""The process's torch thread count, set by `Run` (the one place that decides it).

torch starts with one intra-op thread per core. The networks here are small, so those threads
mostly spin and wait on each other, and on a machine that is busy with anything else (other
runs, the API) they make training many times slower; one thread is the fastest."""

from __future__ import annotations

from service.errors import InvalidValue

DEFAULT_TORCH_THREADS = 1


def set_torch_threads(n: int) -> None:
    """Process-wide (torch has no per-model setting): the last Run built decides."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InvalidValue("torch_threads", n, "must be an integer >= 1")
    import torch

    if torch.get_num_threads() != n:
        torch.set_num_threads(n)
