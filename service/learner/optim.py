"""Adam for the actor-critic learners: torch's fused CPU kernel called directly.

`torch.optim.Adam(fused=True).step()` spends most of its time on one core outside the kernel
(hooks, grouping by device and dtype, per-parameter checks: about 0.2 ms a call, three calls
per SAC update), and `zero_grad` plus `backward` fill and clear `.grad` for every parameter
the loss reaches. Here one `torch.autograd.grad` computes the gradients of the listed
parameters only (so a loss through frozen networks, such as the actor's through the critics,
costs no weight gradients of theirs), and the same fused kernel applies them. The moments
and step counts live in a `torch.optim.Adam`'s state, created as it creates them, so
checkpoints (`optim_tensors`, `load_optim`) and their format are unchanged;
tests/service/test_learner.py checks each step bit for bit against `Adam.step`.
"""

from __future__ import annotations

from collections.abc import Iterable

import torch


class FusedAdam:
    def __init__(self, params: Iterable[torch.nn.Parameter], lr: float) -> None:
        self.params = list(params)
        self.optimizer = torch.optim.Adam(self.params, lr=lr, fused=True)

    def _state(self) -> tuple[list[torch.Tensor], list[torch.Tensor], list[torch.Tensor]]:
        """(exp_avg, exp_avg_sq, step) per parameter, made as Adam makes them on its first
        step; read each time, since loading a checkpoint replaces them."""
        state = self.optimizer.state
        for p in self.params:
            if p not in state or not state[p]:
                state[p] = {"step": torch.zeros((), dtype=torch.float32),
                            "exp_avg": torch.zeros_like(p, memory_format=torch.preserve_format),
                            "exp_avg_sq": torch.zeros_like(p,
                                                           memory_format=torch.preserve_format)}
        rows = [state[p] for p in self.params]
        return ([r["exp_avg"] for r in rows], [r["exp_avg_sq"] for r in rows],
                [r["step"] for r in rows])

    def minimize(self, loss: torch.Tensor) -> None:
        """One Adam step on the gradient of `loss` with respect to this optimizer's
        parameters."""
        grads = list(torch.autograd.grad(loss, self.params))
        exp_avgs, exp_avg_sqs, steps = self._state()
        group = self.optimizer.param_groups[0]
        beta1, beta2 = group["betas"]
        with torch.no_grad():
            torch._foreach_add_(steps, 1)
            torch._fused_adam_(self.params, grads, exp_avgs, exp_avg_sqs, [], steps,
                               amsgrad=False, lr=float(group["lr"]), beta1=float(beta1),
                               beta2=float(beta2), weight_decay=float(group["weight_decay"]),
                               eps=float(group["eps"]), maximize=False, grad_scale=None,
                               found_inf=None)
