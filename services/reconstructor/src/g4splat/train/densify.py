"""Adaptive density control of 3DGS/2DGS: clone, split and prune surfels, reset opacities.

Every change of the surfel set goes through `_swap`, which replaces a parameter in the model
and in Adam together, carrying Adam's moments for surviving surfels and starting new surfels
(and reset parameters) with zero moments, as the 3DGS code does.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from g4splat.render.surfel_model import SurfelModel, quaternion_to_matrix
from g4splat.train.config import TrainConfig
from g4splat.train.optim import SurfelOptimizer


@dataclass(frozen=True)
class SurfelTensors:
    """Raw parameters of a batch of surfels (same layout as `SurfelModel`'s parameters)."""

    means: Tensor
    quats: Tensor
    log_scales: Tensor
    opacity_logits: Tensor
    sh_dc: Tensor
    sh_rest: Tensor

    @classmethod
    def of(cls, model: SurfelModel, index: Tensor) -> SurfelTensors:
        """The surfels `index` ([M] long or [N] bool) of `model`, detached copies."""
        return cls(*(getattr(model, name).detach()[index] for name in SurfelModel.PARAMETER_NAMES))


@dataclass(frozen=True)
class DensifyReport:
    """What one densification step did: counts of surfels."""

    cloned: int
    split: int
    pruned: int
    total: int


class DensificationStats:
    """Per-surfel statistics gathered between densification steps.

    Attributes:
        grad_sum: [N] sum of the screen-space gradient norms over the views that saw it.
        seen: [N] number of such views.
        max_radii: [N] largest screen radius (pixels) over those views.
    """

    def __init__(self, n: int, device: torch.device | str = "cpu") -> None:
        self.grad_sum = torch.zeros(n, device=device)
        self.seen = torch.zeros(n, device=device)
        self.max_radii = torch.zeros(n, device=device)

    def accumulate(self, signal: Tensor, radii: Tensor) -> None:
        """Add one view: `signal` [N] densification signal, `radii` [N] pixels (0 = unseen)."""
        visible = radii > 0
        self.grad_sum[visible] += signal.detach()[visible].to(self.grad_sum)
        self.seen[visible] += 1
        self.max_radii[visible] = torch.maximum(self.max_radii[visible], radii[visible].to(self.max_radii))

    def mean_grad(self) -> Tensor:
        """[N] average signal over the views that saw each surfel (0 if none did)."""
        return torch.where(self.seen > 0, self.grad_sum / self.seen.clamp(min=1), torch.zeros_like(self.grad_sum))


def _swap(
    optimizer: SurfelOptimizer,
    model: SurfelModel,
    name: str,
    value: Tensor,
    exp_avg: Tensor | None,
    exp_avg_sq: Tensor | None,
) -> None:
    group = optimizer.group(name)
    old = group["params"][0]
    state = optimizer.adam.state.pop(old, None)
    param = model.set_parameter(name, value)
    group["params"][0] = param
    if state is not None and exp_avg is not None and exp_avg_sq is not None:
        state["exp_avg"] = exp_avg
        state["exp_avg_sq"] = exp_avg_sq
        optimizer.adam.state[param] = state


def keep_surfels(optimizer: SurfelOptimizer, model: SurfelModel, keep: Tensor) -> None:
    """Keep only surfels `keep` ([N] bool) in the model and in Adam's moments."""
    for name in SurfelModel.PARAMETER_NAMES:
        state = optimizer.state_of(name)
        avg = state["exp_avg"][keep] if state else None
        avg_sq = state["exp_avg_sq"][keep] if state else None
        _swap(optimizer, model, name, getattr(model, name).detach()[keep], avg, avg_sq)


def append_surfels(optimizer: SurfelOptimizer, model: SurfelModel, new: SurfelTensors) -> None:
    """Append surfels `new` to the model; their Adam moments start at zero."""
    for name in SurfelModel.PARAMETER_NAMES:
        extra = getattr(new, name).to(getattr(model, name))
        state = optimizer.state_of(name)
        avg = torch.cat([state["exp_avg"], torch.zeros_like(extra)]) if state else None
        avg_sq = torch.cat([state["exp_avg_sq"], torch.zeros_like(extra)]) if state else None
        _swap(optimizer, model, name, torch.cat([getattr(model, name).detach(), extra]), avg, avg_sq)


def reset_parameter(optimizer: SurfelOptimizer, model: SurfelModel, name: str, value: Tensor) -> None:
    """Set parameter `name` to `value` (same shape) and zero its Adam moments."""
    state = optimizer.state_of(name)
    zeros = torch.zeros_like(value) if state else None
    _swap(optimizer, model, name, value, zeros, None if zeros is None else torch.zeros_like(value))


def reset_opacity(optimizer: SurfelOptimizer, model: SurfelModel, max_opacity: float = 0.01) -> None:
    """3DGS opacity reset: opacities become min(opacity, max_opacity), moments zeroed."""
    clamped = torch.minimum(model.opacities.detach(), torch.tensor(max_opacity))
    reset_parameter(optimizer, model, "opacity_logits", torch.logit(clamped))


def _within_budget(
    clone: Tensor, split: Tensor, grads: Tensor, capacity: int, split_count: int
) -> tuple[Tensor, Tensor]:
    cost = clone.long() + split.long() * (split_count - 1)
    if int(cost.sum()) <= capacity:
        return clone, split
    order = torch.argsort(torch.where(cost > 0, grads, torch.full_like(grads, -1.0)), descending=True)
    affordable = torch.cumsum(cost[order], dim=0) <= capacity
    chosen = torch.zeros_like(clone)
    chosen[order[affordable]] = True
    return clone & chosen, split & chosen


def split_children(
    model: SurfelModel, index: Tensor, count: int, divisor: float, generator: torch.Generator | None
) -> SurfelTensors:
    """`count` children of each surfel `index` [M] (3DGS split, flattened to the surfel plane).

    Children are drawn from the parent's Gaussian in its tangent plane (zero spread along the
    normal, as in 2DGS) and get scales parent / (divisor x count); other parameters are copied.
    Returns [M x count] surfels, grouped by child rank.
    """
    parents = SurfelTensors.of(model, index)
    scales = torch.exp(parents.log_scales).repeat(count, 1)
    noise = torch.randn(scales.shape, generator=generator, device=scales.device) * scales
    offsets_local = torch.cat([noise, torch.zeros_like(noise[:, :1])], dim=-1)
    rotations = quaternion_to_matrix(parents.quats).repeat(count, 1, 1)
    means = parents.means.repeat(count, 1) + torch.einsum("nij,nj->ni", rotations, offsets_local)
    return SurfelTensors(
        means=means,
        quats=parents.quats.repeat(count, 1),
        log_scales=torch.log(scales / (divisor * count)),
        opacity_logits=parents.opacity_logits.repeat(count),
        sh_dc=parents.sh_dc.repeat(count, 1, 1),
        sh_rest=parents.sh_rest.repeat(count, 1, 1),
    )


def _concat(parts: list[SurfelTensors]) -> SurfelTensors:
    return SurfelTensors(*(torch.cat([getattr(p, name) for p in parts]) for name in SurfelModel.PARAMETER_NAMES))


def densify_and_prune(
    model: SurfelModel,
    optimizer: SurfelOptimizer,
    stats: DensificationStats,
    config: TrainConfig,
    extent: float,
    *,
    prune_large: bool,
    generator: torch.Generator | None = None,
) -> tuple[DensificationStats, DensifyReport]:
    """One 3DGS/2DGS densification step.

    Surfels whose mean screen-space gradient reaches `densify_grad_threshold` are cloned
    when small (max scale <= percent_dense x extent) and split into `split_count` children
    when large (the parent is removed). Then surfels less opaque than `opacity_cull` are
    pruned, and with `prune_large` (after the first opacity reset) also those whose screen
    radius exceeded `max_screen_radius` or whose scale exceeds `max_world_scale` x extent.
    Growth stops at `max_surfels` (the candidates with the largest gradients go first).

    Args:
        model, optimizer: modified in place (parameters and Adam moments stay aligned).
        stats: statistics since the last step, for the model's current N surfels.
        config: thresholds; extent: scene extent.
        prune_large: apply the screen- and world-size pruning.
        generator: RNG of the split positions.
    Returns:
        fresh (zero) statistics for the new surfel set, and the counts.
    """
    n = model.num_surfels
    grads = stats.mean_grad()
    max_scale = model.scales.detach().max(dim=-1).values
    large = max_scale > config.percent_dense * extent
    hot = grads >= config.densify_grad_threshold
    clone, split = _within_budget(
        hot & ~large, hot & large, grads, max(config.max_surfels - n, 0), config.split_count
    )

    clone_idx = torch.nonzero(clone).squeeze(-1)
    split_idx = torch.nonzero(split).squeeze(-1)
    new = _concat([
        SurfelTensors.of(model, clone_idx),
        split_children(model, split_idx, config.split_count, config.split_scale_divisor, generator),
    ])
    n_new = new.means.shape[0]
    append_surfels(optimizer, model, new)

    drop = torch.cat([split, torch.zeros(n_new, dtype=torch.bool, device=split.device)])
    drop |= model.opacities.detach() < config.opacity_cull
    if prune_large:
        radii = torch.cat([stats.max_radii, torch.zeros(n_new, device=stats.max_radii.device)])
        too_big_on_screen = radii > config.max_screen_radius
        too_big_in_world = model.scales.detach().max(dim=-1).values > config.max_world_scale * extent
        drop |= too_big_on_screen | too_big_in_world
    keep_surfels(optimizer, model, ~drop)

    n_split = int(split_idx.numel())
    report = DensifyReport(
        cloned=int(clone_idx.numel()),
        split=n_split,
        pruned=int(drop.sum()) - n_split,
        total=model.num_surfels,
    )
    return DensificationStats(model.num_surfels, device=model.means.device), report
