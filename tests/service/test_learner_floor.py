"""bench/learner_floor.py's product recorder and its ceiling arithmetic."""

import pytest
import torch

from bench.learner_floor import Product, ceiling, record_products, time_product


def test_records_the_forward_and_backward_products_with_their_layouts() -> None:
    gen = torch.Generator().manual_seed(0)
    x = torch.randn(8, 5, generator=gen)
    w1 = torch.randn(5, 7, generator=gen, requires_grad=True)
    w2 = torch.randn(3, 7, generator=gen, requires_grad=True)  # nn.Linear's [out, in]
    b2 = torch.zeros(3, requires_grad=True)

    def step() -> None:
        h = torch.relu(x @ w1)
        loss = torch.nn.functional.linear(h, w2, b2).sum()
        torch.autograd.grad(loss, [w1, w2, b2])

    seen = record_products(step)
    ops = [p.op for p in seen]
    # forward: x @ w1 and linear's addmm; backward: linear's input and weight gradients, w1's
    assert ops.count("addmm") == 1 and ops.count("mm") == 4, ops
    addmm = next(p for p in seen if p.op == "addmm")
    assert addmm.tensors == (((3,), (1,)), ((8, 7), (7, 1)), ((7, 3), (1, 7)))  # w2.t()
    assert sum(p.flops for p in seen) == 2 * (8 * 5 * 7) * 2 + 2 * (8 * 7 * 3) * 3


def test_a_product_is_replayed_on_its_own_sizes_and_strides() -> None:
    product = Product("addmm", (((3,), (1,)), ((8, 7), (7, 1)), ((7, 3), (1, 7))),
                      (("alpha", 1.0), ("beta", 1.0)))
    seconds = time_product(product, rounds=2, calls=3)
    assert 0.0 < seconds < 1.0
    with pytest.raises(RuntimeError):
        time_product(Product("mm", (((8, 7), (7, 1)), ((6, 3), (3, 1))), ()), rounds=1,
                     calls=1)


def test_the_ceiling_is_sb3s_frame_over_the_products_plus_the_rest_of_a_frame() -> None:
    row = {"products_ms": 4.0, "update_ms": 7.0, "ours_frame_ms": 8.0, "sb3_frame_ms": 12.0}
    out = ceiling(row)
    assert out["outside_update_ms"] == 1.0
    assert out["ratio"] == 1.5 and out["ceiling"] == 12.0 / 5.0
    assert out["products_share_of_sb3_frame"] == 4.0 / 12.0
