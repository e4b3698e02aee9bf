"""Adam for the actor-critic learners: torch's fused CPU kernel called directly.

`torch.optim.Adam(fused=True).step()` spends most of its time on one core outside the kernel
(hooks, grouping by device and dtype, per-parameter checks: about 0.2 ms a call, three calls
per SAC update), and `zero_grad` plus `backward` fill and clear `.grad` for every parameter
the loss reaches. Here one `torch.autograd.grad` computes the gradients of the listed
parameters only (so a loss through frozen networks, such as the actor's through the critics,
costs no weight gradients of theirs), and the same fused kernel applies them. The moments
and step counts live in a `torch.optim.Adam`'s state (`torch_adam`), created as it creates
them, so checkpoints (`optim_tensors`, `load_optim`) and their format are unchanged. Gradient
clipping by global norm is `clip_grad_norm_`'s foreach arithmetic without its wrappers.
tests/service/test_learner.py checks each step bit for bit against `clip_grad_norm_` and
`Adam.step`.
"""

from __future__ import annotations

from collections.abc import Iterable

import torch


class FusedAdam:
    def __init__(self, params: Iterable[torch.nn.Parameter], lr: float) -> None:
        self.params = list(params)
        self.torch_adam = torch.optim.Adam(self.params, lr=lr, fused=True)

    def _state(self, params: list[torch.nn.Parameter]
               ) -> tuple[list[torch.Tensor], list[torch.Tensor], list[torch.Tensor]]:
        """(exp_avg, exp_avg_sq, step) per parameter, made as Adam makes them on its first
        step; read each time, since loading a checkpoint replaces them."""
        state = self.torch_adam.state
        for p in params:
            if p not in state or not state[p]:
                state[p] = {"step": torch.zeros((), dtype=torch.float32),
                            "exp_avg": torch.zeros_like(p, memory_format=torch.preserve_format),
                            "exp_avg_sq": torch.zeros_like(p,
                                                           memory_format=torch.preserve_format)}
        rows = [state[p] for p in params]
        return ([r["exp_avg"] for r in rows], [r["exp_avg_sq"] for r in rows],
                [r["step"] for r in rows])

    def moments(self) -> tuple[list[torch.Tensor], list[torch.Tensor], list[torch.Tensor]]:
        """(exp_avg, exp_avg_sq, step) of every parameter, for a caller that applies the fused
        kernel itself (service/learner/native)."""
        return self._state(self.params)

    def minimize(self, loss: torch.Tensor, max_grad_norm: float | None = None) -> None:
        """One Adam step on the gradient of `loss` with respect to this optimizer's
        parameters (clipped to `max_grad_norm` first, if given). A parameter the loss does not
        reach is left alone, as Adam leaves one whose .grad is None."""
        found = torch.autograd.grad(loss, self.params, allow_unused=True)
        pairs = [(p, g) for p, g in zip(self.params, found, strict=True) if g is not None]
        params, grads = [p for p, _ in pairs], [g for _, g in pairs]
        exp_avgs, exp_avg_sqs, steps = self._state(params)
        group = self.torch_adam.param_groups[0]
        beta1, beta2 = group["betas"]
        with torch.no_grad():
            if max_grad_norm is not None:
                total = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads, 2.0)))
                torch._foreach_mul_(grads, torch.clamp(max_grad_norm / (total + 1e-6), max=1.0))
            torch._foreach_add_(steps, 1)
            torch._fused_adam_(params, grads, exp_avgs, exp_avg_sqs, [], steps,
                               amsgrad=False, lr=float(group["lr"]), beta1=float(beta1),
                               beta2=float(beta2), weight_decay=float(group["weight_decay"]),
                               eps=float(group["eps"]), maximize=False, grad_scale=None,
                               found_inf=None)
