from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from g4splat.render.surfel_model import SurfelModel
from g4splat.train.config import TrainConfig
from g4splat.train.densify import (
    DensificationStats,
    SurfelTensors,
    append_surfels,
    densify_and_prune,
    keep_surfels,
    reset_opacity,
    split_children,
)
from g4splat.train.optim import SurfelOptimizer, exponential_lr, scene_extent

EXTENT = 2.0


def make_model(n: int, *, scale: float, opacity: float = 0.5, seed: int = 0) -> SurfelModel:
    gen = torch.Generator().manual_seed(seed)
    return SurfelModel(
        means=torch.randn(n, 3, generator=gen),
        quats=torch.randn(n, 4, generator=gen),
        log_scales=torch.full((n, 2), math.log(scale)),
        opacity_logits=torch.full((n,), math.log(opacity / (1 - opacity))),
        sh_dc=torch.randn(n, 1, 3, generator=gen),
        sh_rest=torch.zeros(n, 15, 3),
    )


def take_a_step(model: SurfelModel, opt: SurfelOptimizer) -> None:
    loss = sum((getattr(model, name) ** 2).sum() for name in SurfelModel.PARAMETER_NAMES)
    opt.zero_grad()
    loss.backward()
    opt.step()


def assert_adam_consistent(model: SurfelModel, opt: SurfelOptimizer) -> None:
    for name in SurfelModel.PARAMETER_NAMES:
        param = getattr(model, name)
        assert opt.group(name)["params"][0] is param
        state = opt.state_of(name)
        assert state["exp_avg"].shape == param.shape
        assert state["exp_avg_sq"].shape == param.shape
    assert len(opt.adam.state) == len(SurfelModel.PARAMETER_NAMES)


def test_exponential_lr_endpoints_and_midpoint():
    assert math.isclose(exponential_lr(0, 1e-2, 1e-4, 100), 1e-2)
    assert math.isclose(exponential_lr(100, 1e-2, 1e-4, 100), 1e-4)
    assert math.isclose(exponential_lr(500, 1e-2, 1e-4, 100), 1e-4)
    assert math.isclose(exponential_lr(50, 1e-2, 1e-4, 100), 1e-3)


def test_scene_extent_is_the_3dgs_camera_radius():
    angles = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    centres = np.stack([2 * np.cos(angles), 2 * np.sin(angles), np.ones(8)], axis=1)
    assert math.isclose(scene_extent(centres), 2.2)
    one = np.zeros((1, 3))
    assert scene_extent(one) == 1.0
    assert math.isclose(scene_extent(one, points=np.array([[0.0, 0, 3], [0, 1, 1]])), 3.3)


def test_optimizer_uses_the_2dgs_learning_rates():
    cfg = TrainConfig(iterations=100)
    opt = SurfelOptimizer(make_model(4, scale=0.1), cfg, extent=EXTENT)
    assert math.isclose(opt.group("means")["lr"], 1.6e-4 * EXTENT)
    assert math.isclose(opt.group("sh_dc")["lr"], 2.5e-3)
    assert math.isclose(opt.group("sh_rest")["lr"], 2.5e-3 / 20)
    assert math.isclose(opt.group("opacity_logits")["lr"], 0.05)
    assert math.isclose(opt.group("log_scales")["lr"], 5e-3)
    assert math.isclose(opt.group("quats")["lr"], 1e-3)
    opt.set_step(100)
    assert math.isclose(opt.group("means")["lr"], 1.6e-6 * EXTENT)


def test_keep_and_append_carry_adam_moments():
    model = make_model(6, scale=0.1)
    opt = SurfelOptimizer(model, TrainConfig(), extent=EXTENT)
    take_a_step(model, opt)
    before = {name: opt.state_of(name)["exp_avg"].clone() for name in SurfelModel.PARAMETER_NAMES}
    keep = torch.tensor([True, False, True, True, False, True])
    keep_surfels(opt, model, keep)
    assert model.num_surfels == 4
    assert_adam_consistent(model, opt)
    for name in SurfelModel.PARAMETER_NAMES:
        assert torch.equal(opt.state_of(name)["exp_avg"], before[name][keep])

    new = SurfelTensors.of(model, torch.tensor([0, 1]))
    append_surfels(opt, model, new)
    assert model.num_surfels == 6
    assert_adam_consistent(model, opt)
    for name in SurfelModel.PARAMETER_NAMES:
        assert torch.equal(opt.state_of(name)["exp_avg"][:4], before[name][keep])
        assert (opt.state_of(name)["exp_avg"][4:] == 0).all()
    take_a_step(model, opt)
    assert_adam_consistent(model, opt)


def test_split_children_lie_in_the_parent_plane_with_shrunk_scales():
    model = make_model(5, scale=0.3)
    children = split_children(model, torch.arange(5), 2, 0.8, torch.Generator().manual_seed(0))
    assert children.means.shape == (10, 3)
    normals = model.normals().detach().repeat(2, 1)
    offsets = children.means - model.means.detach().repeat(2, 1)
    assert torch.allclose((offsets * normals).sum(-1), torch.zeros(10), atol=1e-5)
    assert offsets.norm(dim=-1).min() > 0
    assert torch.allclose(children.log_scales.exp(), torch.full((10, 2), 0.3 / 1.6))


def test_densify_counts_clone_split_prune_and_keeps_adam_consistent():
    cfg = TrainConfig()
    small = make_model(4, scale=0.001, seed=1)  # max scale <= 0.01 * extent: cloned when hot
    large = make_model(3, scale=0.2, seed=2)  # > 0.01 * extent: split when hot
    faint = make_model(2, scale=0.001, opacity=0.01, seed=3)  # pruned (opacity < 0.05)
    parts = [small, large, faint]
    model = SurfelModel(*(torch.cat([getattr(p, n).detach() for p in parts]) for n in SurfelModel.PARAMETER_NAMES))
    opt = SurfelOptimizer(model, cfg, extent=EXTENT)
    take_a_step(model, opt)
    # take_a_step moved the parameters a little; restore exact opacities.
    with torch.no_grad():
        model.opacity_logits[:7] = math.log(0.5 / 0.5)
        model.opacity_logits[7:] = math.log(0.01 / 0.99)

    stats = DensificationStats(9)
    signal = torch.tensor([1e-3, 1e-3, 1e-5, 0.0, 1e-3, 1e-3, 1e-5, 1e-3, 0.0])
    radii = torch.tensor([3, 3, 3, 0, 4, 4, 4, 2, 2])
    stats.accumulate(signal, radii)
    stats.accumulate(signal, radii)
    new_stats, report = densify_and_prune(
        model, opt, stats, cfg, EXTENT, prune_large=False, generator=torch.Generator().manual_seed(0)
    )
    # Hot and small: 0, 1 and the faint 7; hot and large: 4, 5. Pruned: the faint 7, 8 and
    # the clone of 7; the split parents 4, 5 are replaced by their children.
    assert report.cloned == 3
    assert report.split == 2
    assert report.pruned == 3
    assert report.total == 9 + 3 + 2 * 2 - 2 - 3
    assert model.num_surfels == report.total
    assert new_stats.grad_sum.shape == (model.num_surfels,) and (new_stats.seen == 0).all()
    assert (model.opacities >= cfg.opacity_cull).all()
    assert_adam_consistent(model, opt)
    take_a_step(model, opt)
    assert_adam_consistent(model, opt)


def test_densify_prunes_large_surfels_only_when_asked():
    cfg = TrainConfig()
    model = make_model(3, scale=0.05)
    with torch.no_grad():
        model.log_scales[2] = math.log(0.5)  # 0.5 > 0.1 * extent
    opt = SurfelOptimizer(model, cfg, extent=EXTENT)
    stats = DensificationStats(3)
    stats.accumulate(torch.zeros(3), torch.tensor([5, 30, 5]))  # surfel 1 exceeds 20 px
    _, report = densify_and_prune(model, opt, stats, cfg, EXTENT, prune_large=False)
    assert report.pruned == 0 and model.num_surfels == 3
    _, report = densify_and_prune(model, opt, stats, cfg, EXTENT, prune_large=True)
    assert report.pruned == 2 and model.num_surfels == 1


def test_densify_respects_max_surfels_preferring_large_gradients():
    cfg = TrainConfig(max_surfels=12)
    model = make_model(10, scale=0.001)
    opt = SurfelOptimizer(model, cfg, extent=EXTENT)
    stats = DensificationStats(10)
    signal = torch.linspace(1e-3, 2e-3, 10)
    stats.accumulate(signal, torch.ones(10))
    _, report = densify_and_prune(model, opt, stats, cfg, EXTENT, prune_large=False)
    assert report.cloned == 2 and model.num_surfels == 12
    assert torch.equal(model.means[10:], model.means[8:10])


def test_stats_average_over_views_that_saw_each_surfel():
    stats = DensificationStats(3)
    stats.accumulate(torch.tensor([1.0, 2.0, 3.0]), torch.tensor([1, 0, 2]))
    stats.accumulate(torch.tensor([3.0, 2.0, 5.0]), torch.tensor([1, 1, 0]))
    assert torch.equal(stats.mean_grad(), torch.tensor([2.0, 2.0, 3.0]))
    assert torch.equal(stats.max_radii, torch.tensor([1.0, 1.0, 2.0]))


@pytest.mark.parametrize("stepped", [False, True])
def test_reset_opacity_clamps_and_zeroes_moments(stepped):
    model = make_model(5, scale=0.01, opacity=0.6)
    with torch.no_grad():
        model.opacity_logits[0] = math.log(0.005 / 0.995)
    opt = SurfelOptimizer(model, TrainConfig(), extent=EXTENT)
    if stepped:
        take_a_step(model, opt)
    low = model.opacities[0].item()
    reset_opacity(opt, model, 0.01)
    assert torch.allclose(model.opacities[1:], torch.full((4,), 0.01))
    assert math.isclose(model.opacities[0].item(), low, rel_tol=1e-5)
    if stepped:
        assert_adam_consistent(model, opt)
        assert (opt.state_of("opacity_logits")["exp_avg"] == 0).all()
    else:
        assert opt.state_of("opacity_logits") == {}
