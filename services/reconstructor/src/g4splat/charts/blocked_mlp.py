"""A ReLU MLP over many rows, evaluated in row blocks that stay in the CPU's cache.

The chart deformation runs its MLP on every pixel of every chart (tens of thousands of rows,
64 wide). Through autograd each layer's activation, ReLU output and gradient is a separate
full-size tensor: the elementwise steps then run at memory (and page-fault) speed and cost as
much as the matrix products. Here forward and backward go block by block, in place where they
can, and the backward recomputes a block's activations rather than keeping them. The result equals
`nn.Sequential(Linear, ReLU, ..., Linear)` up to float round-off (weight gradients are summed
block by block).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from torch import Tensor, nn

BLOCK_ROWS = 2048
"""Rows per block: a 2048 x 64 float32 block is 512 KiB, within a core's L2 cache."""


def _hidden(x: Tensor, weights: Sequence[Tensor], biases: Sequence[Tensor]) -> list[Tensor]:
    """The ReLU outputs of every hidden layer for a block of rows x."""
    out = []
    h = x
    for w, b in zip(weights[:-1], biases[:-1], strict=True):
        h = torch.addmm(b, h, w.t()).relu_()
        out.append(h)
    return out


class _BlockedMLP(torch.autograd.Function):
    """Saves only the input: the backward recomputes each block's hidden layers, so no full-size
    activation is ever written (fresh memory costs a page fault per 4 KiB on first touch)."""

    @staticmethod
    def forward(ctx: Any, x: Tensor, block: int, *params: Tensor) -> Tensor:
        weights, biases = params[0::2], params[1::2]
        out = x.new_empty(x.shape[0], weights[-1].shape[0])
        for start in range(0, x.shape[0], block):
            rows = x[start : start + block]
            last = _hidden(rows, weights, biases)[-1] if len(weights) > 1 else rows
            torch.addmm(biases[-1], last, weights[-1].t(), out=out[start : start + block])
        ctx.block = block
        ctx.save_for_backward(x, *params)
        return out

    @staticmethod
    def backward(ctx: Any, grad_out: Tensor) -> tuple[Tensor | None, ...]:
        x, *params = ctx.saved_tensors
        weights, biases = params[0::2], params[1::2]
        layers = len(weights)
        grad_w = [torch.zeros_like(w) for w in weights]
        grad_b = [torch.zeros_like(b) for b in biases]
        grad_x = torch.empty_like(x) if ctx.needs_input_grad[0] else None
        grad_out = grad_out.contiguous()
        for start in range(0, x.shape[0], ctx.block):
            stop = start + ctx.block
            inputs = [x[start:stop], *_hidden(x[start:stop], weights, biases)]  # inputs[l] feeds layer l
            g = grad_out[start:stop]
            for layer in range(layers - 1, -1, -1):
                a = inputs[layer]
                grad_w[layer].addmm_(g.t(), a)
                grad_b[layer].add_(g.sum(dim=0))
                if layer > 0:
                    # Through the ReLU whose output is a, in one pass (as autograd's own ReLU backward).
                    g = torch.ops.aten.threshold_backward(g @ weights[layer], a, 0)
                elif grad_x is not None:
                    torch.mm(g, weights[0], out=grad_x[start:stop])
        grads: list[Tensor | None] = []
        for gw, gb in zip(grad_w, grad_b, strict=True):
            grads += [gw, gb]
        return (grad_x, None, *grads)


def linear_layers(mlp: nn.Sequential) -> list[nn.Linear]:
    """The Linear layers of a `Linear, ReLU, ..., Linear` stack.

    Raises:
        ValueError: the stack is not of that form.
    """
    modules = list(mlp)
    linears = modules[0::2]
    if not linears or not all(isinstance(m, nn.Linear) for m in linears) or not all(
        isinstance(m, nn.ReLU) for m in modules[1::2]
    ) or len(modules) % 2 == 0:
        raise ValueError("expected an nn.Sequential of Linear layers separated by ReLU")
    return linears  # type: ignore[return-value]


def blocked_mlp(x: Tensor, layers: Sequence[nn.Linear], block: int = BLOCK_ROWS) -> Tensor:
    """`layers` with a ReLU between each two, on rows x [R, F_in] (contiguous) -> [R, F_out]."""
    params: list[Tensor] = []
    for layer in layers:
        params += [layer.weight, layer.bias]
    return _BlockedMLP.apply(x.contiguous(), block, *params)
