"""A ReLU MLP over many rows, evaluated in row blocks that stay in the CPU's cache.

The chart deformation runs its MLP on every pixel of every chart (tens of thousands of rows,
64 wide). Through autograd each layer's activation, ReLU output and gradient is a separate
full-size tensor: the elementwise steps then run at memory (and page-fault) speed and cost as
much as the matrix products. Here forward and backward go block by block, in place where they
can. The forward writes the hidden activations into a `HiddenStore` that the caller keeps from
one call to the next, so the backward reads them instead of recomputing them (a quarter of the
MLP's arithmetic) and no call touches fresh memory. The result equals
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


class HiddenStore:
    """Memory for the hidden activations a forward keeps for its backward, reused by every call
    with the same rows and widths (fresh memory costs a page fault per 4 KiB on first touch).

    A forward overwrites the previous one's activations in place: autograd's version check then
    refuses the backward of the earlier graph instead of letting it read the new values.
    """

    def __init__(self) -> None:
        self._memory: Tensor | None = None

    def views(self, rows: int, widths: Sequence[int], like: Tensor) -> list[Tensor]:
        """One [rows, width] contiguous view per width, all of one buffer."""
        size = rows * sum(widths)
        memory = self._memory
        if memory is None or memory.numel() != size or memory.dtype != like.dtype or memory.device != like.device:
            memory = self._memory = like.new_empty(size)
        out, offset = [], 0
        for width in widths:
            out.append(memory[offset : offset + rows * width].view(rows, width))
            offset += rows * width
        return out


def _forward_block(
    x: Tensor, weights: Sequence[Tensor], biases: Sequence[Tensor], hidden: Sequence[Tensor], out: Tensor
) -> None:
    """Rows x [B, F_in] through the MLP into out [B, F_out]; each hidden ReLU output into hidden[l] [B, W_l]."""
    h = x
    for w, b, store in zip(weights[:-1], biases[:-1], hidden, strict=True):
        h = torch.addmm(b, h, w.t(), out=store).relu_()
    torch.addmm(biases[-1], h, weights[-1].t(), out=out)


class _BlockedMLP(torch.autograd.Function):
    """Saves the input and the hidden activations (views of the caller's `HiddenStore`)."""

    @staticmethod
    def forward(ctx: Any, x: Tensor, block: int, store: HiddenStore, *params: Tensor) -> Tensor:
        weights, biases = params[0::2], params[1::2]
        hidden = store.views(x.shape[0], [w.shape[0] for w in weights[:-1]], x)
        out = x.new_empty(x.shape[0], weights[-1].shape[0])
        for start in range(0, x.shape[0], block):
            rows = slice(start, start + block)
            _forward_block(x[rows], weights, biases, [h[rows] for h in hidden], out[rows])
        ctx.block = block
        ctx.layers = len(weights)
        ctx.save_for_backward(x, *hidden, *params)
        return out

    @staticmethod
    def backward(ctx: Any, grad_out: Tensor) -> tuple[Tensor | None, ...]:
        x, *saved = ctx.saved_tensors
        hidden, params = saved[: ctx.layers - 1], saved[ctx.layers - 1 :]
        weights = params[0::2]
        inputs = [x, *hidden]  # inputs[l] feeds layer l
        grad_w = [torch.zeros_like(w) for w in weights]
        grad_b = [torch.zeros_like(b) for b in params[1::2]]
        grad_x = torch.empty_like(x) if ctx.needs_input_grad[0] else None
        grad_out = grad_out.contiguous()
        # Two block-sized gradients, one layer's in and out, reused by every block: a fresh
        # product per layer and block costs more in allocation and cache misses than in arithmetic.
        widest = max(w.shape[1] for w in weights[1:]) if ctx.layers > 1 else 0
        scratch = x.new_empty(2, min(ctx.block, x.shape[0]) * widest)
        for start in range(0, x.shape[0], ctx.block):
            rows = slice(start, start + ctx.block)
            g = grad_out[rows]
            for layer in range(ctx.layers - 1, -1, -1):
                a = inputs[layer][rows]
                grad_w[layer].addmm_(g.t(), a)
                grad_b[layer].add_(g.sum(dim=0))
                if layer > 0:
                    w = weights[layer]
                    below = scratch[layer % 2, : a.numel()].view_as(a)
                    if w.shape[0] == 1:  # a one-output layer: the product is an outer product
                        torch.mul(g, w, out=below)
                    else:
                        torch.mm(g, w, out=below)
                    # Through the ReLU whose output is a, in place (as autograd's own ReLU backward).
                    g = torch.ops.aten.threshold_backward.grad_input(below, a, 0, grad_input=below)
                elif grad_x is not None:
                    torch.mm(g, weights[0], out=grad_x[rows])
        grads: list[Tensor | None] = []
        for gw, gb in zip(grad_w, grad_b, strict=True):
            grads += [gw, gb]
        return (grad_x, None, None, *grads)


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


def blocked_mlp(x: Tensor, layers: Sequence[nn.Linear], store: HiddenStore, block: int = BLOCK_ROWS) -> Tensor:
    """`layers` with a ReLU between each two, on rows x [R, F_in] -> [R, F_out].

    `store` holds the hidden activations when a backward may follow (the caller keeps it
    between calls); without grad the blocks reuse one block's worth of memory instead.
    """
    params: list[Tensor] = []
    for layer in layers:
        params += [layer.weight, layer.bias]
    x = x.contiguous()
    if torch.is_grad_enabled() and (x.requires_grad or any(p.requires_grad for p in params)):
        return _BlockedMLP.apply(x, block, store, *params)
    weights, biases = params[0::2], params[1::2]
    out = x.new_empty(x.shape[0], weights[-1].shape[0])
    with torch.no_grad():
        hidden = [x.new_empty(min(block, x.shape[0]), w.shape[0]) for w in weights[:-1]]
        for start in range(0, x.shape[0], block):
            rows = slice(start, start + block)
            n = out[rows].shape[0]
            _forward_block(x[rows], weights, biases, [h[:n] for h in hidden], out[rows])
    return out
