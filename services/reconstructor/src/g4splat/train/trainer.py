"""`train_surfels`: fit a surfel model to posed views (2DGS optimisation with G4Splat's losses).

Each iteration renders one view (views are visited in a seeded random order, each once per
pass, as in 3DGS), adds up the losses of `compute_losses`, steps Adam, and between
`densify_from` and `densify_until` grows and prunes the surfels (3DGS/2DGS density control).
Everything random draws from generators seeded by `seed` and the losses use only
deterministic CPU kernels, so with a deterministic rasterizer (the native `cpu` backend) the
same inputs and seed give bit-identical parameters.
"""

from __future__ import annotations

import copy
import random
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, fields

import numpy as np
import torch
from torch import Tensor

from g4splat.geometry.depth import face_camera, normals_from_depth
from g4splat.render import (
    RasterBackend,
    RasterConfig,
    RasterOutput,
    ScreenGradScale,
    rasterize_surfels,
)
from g4splat.render.backend_choice import resolve_raster
from g4splat.render.surfel_model import SurfelModel
from g4splat.render.views import TrainView
from g4splat.train.config import TrainConfig
from g4splat.train.densify import DensificationStats, DensifyReport, densify_and_prune, reset_opacity
from g4splat.train.losses import (
    CurvatureTarget,
    anisotropy_loss,
    curvature_loss,
    curvature_target,
    depth_distortion_loss,
    depth_loss,
    depth_normal_consistency_loss,
    depth_order_loss,
    normal_prior_loss,
    rgb_loss,
    step_schedule,
    structure_factor,
    supervision_valid,
)
from g4splat.train.optim import SurfelOptimizer, scene_extent
from g4splat.train.snapshot import TrainSnapshot


@dataclass(frozen=True)
class LossValues:
    """One iteration's losses, unweighted (0 where a term is inactive), and their weighted total."""

    rgb: float = 0.0
    distortion: float = 0.0
    normal_consistency: float = 0.0
    depth: float = 0.0
    depth_normal: float = 0.0
    normal_prior: float = 0.0
    curvature: float = 0.0
    depth_order: float = 0.0
    anisotropy: float = 0.0
    total: float = 0.0


@dataclass(frozen=True)
class LossTerms:
    """The same terms as tensors (`total` carries the graph)."""

    rgb: Tensor
    distortion: Tensor
    normal_consistency: Tensor
    depth: Tensor
    depth_normal: Tensor
    normal_prior: Tensor
    curvature: Tensor
    depth_order: Tensor
    anisotropy: Tensor
    total: Tensor

    def values(self) -> LossValues:
        return LossValues(**{f.name: float(getattr(self, f.name).detach()) for f in fields(self)})


@dataclass(frozen=True)
class HistoryRecord:
    """Losses of one iteration (recorded every `history_interval` iterations)."""

    iteration: int
    losses: LossValues
    num_surfels: int


@dataclass(frozen=True)
class TrainResult:
    """What `train_surfels` returns.

    Attributes:
        model: the trained surfels (the same object that was passed in, trained in place).
        iterations: iterations run (less than configured when stopped early).
        final_losses: losses of the last iteration.
        history: losses every `history_interval` iterations, and at the last one.
        densifications: what each densification step did.
        seconds: wall time.
        extent: the scene extent used for learning rates and thresholds.
        backend: the rasterizer backend that ran.
        stopped: True when `should_stop` ended training early.
        notes: fallbacks taken (e.g. the native backend missing).
    """

    model: SurfelModel
    iterations: int
    final_losses: LossValues
    history: tuple[HistoryRecord, ...]
    densifications: tuple[DensifyReport, ...]
    seconds: float
    extent: float
    backend: RasterBackend
    stopped: bool
    notes: tuple[str, ...]


@dataclass(frozen=True)
class Supervision:
    """A view's structure supervision, prepared once: camera-facing normals and validities.

    Attributes:
        depth: [H, W] z-depth (NaN where invalid); valid: [H, W] bool.
        normals: [H, W, 3] camera-frame unit normals facing the camera (given, or from the
            depth by finite differences); normals_valid: [H, W] bool.
        curvature: the curvature term's target.
    """

    depth: Tensor
    valid: Tensor
    normals: Tensor
    normals_valid: Tensor
    curvature: CurvatureTarget


@dataclass(frozen=True)
class _PreparedView:
    view: TrainView
    image: Tensor
    world_to_camera: Tensor
    K: Tensor
    supervision: Supervision | None


def prepare_supervision(view: TrainView, device: torch.device) -> Supervision | None:
    """The structure supervision of `view`, or None when it carries no depth."""
    if view.depth is None:
        return None
    K = torch.as_tensor(view.camera.K, dtype=torch.float32, device=device)
    depth = view.depth.to(device=device, dtype=torch.float32)
    mask = None if view.supervision_mask is None else view.supervision_mask.to(device)
    valid = supervision_valid(depth, mask)
    if view.normals is not None:
        normals = torch.nan_to_num(view.normals.to(device=device, dtype=torch.float32))
        normals = torch.nn.functional.normalize(normals, dim=-1)
        normals_valid = valid & (normals.norm(dim=-1) > 0.5)
    else:
        normals, normals_valid = normals_from_depth(depth, K, valid)
    normals = face_camera(normals, K)
    return Supervision(
        depth=depth,
        valid=valid,
        normals=normals,
        normals_valid=normals_valid,
        curvature=curvature_target(normals, depth, K, normals_valid),
    )


def _prepare(view: TrainView, device: torch.device) -> _PreparedView:
    return _PreparedView(
        view=view,
        image=view.image.to(device=device, dtype=torch.float32),
        world_to_camera=torch.as_tensor(view.camera.world_to_camera, dtype=torch.float32, device=device),
        K=torch.as_tensor(view.camera.K, dtype=torch.float32, device=device),
        supervision=prepare_supervision(view, device),
    )


def compute_losses(
    out: RasterOutput,
    view: TrainView,
    supervision: Supervision | None,
    model: SurfelModel,
    iteration: int,
    config: TrainConfig,
    extent: float,
    generator: torch.Generator | None = None,
) -> LossTerms:
    """All loss terms of one rendered view at `iteration` (1-based), and their weighted total.

    total = weight_view x RGB
          + lambda_dist x distortion (after distortion_from)
          + lambda_normal x depth-normal consistency (after normal_consistency_from)
          + factor(it) x (w_depth depth + w_dn depth-normal + w_n normal + w_c curvature)
          + depth_order_weight(it) x depth order                (views with supervision)
          + lambda_anisotropy x anisotropy.
    """
    c = config
    zero = out.rgb.sum() * 0.0
    distortion = normal_consistency = depth_term = depth_normal = normal_prior = curvature = zero
    depth_order = anisotropy = zero
    rgb = rgb_loss(
        out.rgb, view.image.to(out.rgb), lambda_dssim=c.lambda_dssim, window=c.ssim_window, sigma=c.ssim_sigma
    )
    total = view.weight * rgb

    lambda_dist = c.dist_weight() if iteration > c.distortion_from else 0.0
    if lambda_dist > 0:
        distortion = depth_distortion_loss(out.distortion, extent)
        total = total + lambda_dist * distortion
    lambda_normal = c.normal_weight() if iteration > c.normal_consistency_from else 0.0
    if lambda_normal > 0:
        normal_consistency = depth_normal_consistency_loss(out.normals_camera, out.normals_from_depth, out.alpha)
        total = total + lambda_normal * normal_consistency

    s = supervision
    if s is not None and c.structure_enabled:
        factor = structure_factor(
            iteration,
            initial=c.structure_initial_factor,
            interval=c.structure_decay_interval,
            base=c.structure_decay_base,
            minimum=c.structure_min_factor,
        )
        depth = out.depth_expected[..., 0]
        depth_term = depth_loss(depth, s.depth, s.valid, kind=c.depth_loss_kind, extent=extent)
        depth_normal = normal_prior_loss(out.normals_from_depth, s.normals, s.normals_valid)
        normal_prior = normal_prior_loss(out.normals_camera, s.normals, s.normals_valid)
        curvature = curvature_loss(out.normals_camera, s.curvature)
        total = total + factor * (
            c.structure_depth_weight * depth_term
            + c.structure_depth_normal_weight * depth_normal
            + c.structure_normal_weight * normal_prior
            + c.structure_curvature_weight * curvature
        )
        order_weight = step_schedule(iteration, c.depth_order_schedule)
        if order_weight > 0:
            depth_order = depth_order_loss(
                depth, s.depth, s.valid, extent=extent, generator=generator,
                max_shift_ratio=c.depth_order_max_shift_ratio, log_scale=c.depth_order_log_scale,
            )  # fmt: skip
            total = total + order_weight * depth_order

    if c.lambda_anisotropy > 0:
        anisotropy = anisotropy_loss(model.scales, c.anisotropy_max_ratio)
        total = total + c.lambda_anisotropy * anisotropy
    return LossTerms(
        rgb=rgb,
        distortion=distortion,
        normal_consistency=normal_consistency,
        depth=depth_term,
        depth_normal=depth_normal,
        normal_prior=normal_prior,
        curvature=curvature,
        depth_order=depth_order,
        anisotropy=anisotropy,
        total=total,
    )


def _render(model: SurfelModel, pv: _PreparedView, background: Tensor, raster: RasterConfig) -> RasterOutput:
    cam = pv.view.camera
    return rasterize_surfels(
        model.means,
        model.quats,
        model.scales,
        model.opacities,
        model.sh,
        pv.world_to_camera,
        pv.K,
        cam.width,
        cam.height,
        background=background,
        sh_degree=model.active_sh_degree,
        backend=raster.backend,
        config=raster,
    )


def train_surfels(
    model: SurfelModel,
    views: Sequence[TrainView],
    config: TrainConfig,
    *,
    seed: int,
    raster: RasterConfig | None = None,
    progress: Callable[[float, str], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    resume: TrainSnapshot | None = None,
    on_snapshot: Callable[[TrainSnapshot], None] | None = None,
    fingerprint: str = "",
) -> TrainResult:
    """Optimise `model` in place on `views` for `config.iterations` iterations.

    Args:
        model: initial surfels (e.g. `init_from_points.surfels_from_points`); its device is
            the training device.
        views: training views at training resolution (see `views.resize_view`).
        config: the train section.
        seed: seeds the view order, split positions and depth-order pairs.
        raster: rasterizer settings (backend etc.); default `RasterConfig()`. A 'cpu' backend
            whose native build is unavailable falls back to 'torch' (recorded in `notes`).
        progress: called with (fraction done, message) every `history_interval` iterations.
        should_stop: polled every iteration; True ends training early (`stopped`).
        resume: a snapshot of this run to go on from; `model` must then be
            `SurfelModel.from_state(resume.model)` (on the training device).
        on_snapshot: called with the whole training state at most every
            `config.snapshot_interval_s` seconds (never after the last iteration).
        fingerprint: identifies the run in the snapshots it makes.
    Returns:
        a TrainResult.
    """
    if not views:
        raise ValueError("train_surfels needs at least one view")
    start = time.perf_counter()
    c = config
    raster, notes = resolve_raster(raster or RasterConfig())
    device = model.means.device
    prepared = [_prepare(v, device) for v in views]
    centres = np.stack([v.camera.center for v in views])
    if resume is None:
        extent = scene_extent(centres, margin=c.extent_margin, points=model.means.detach().cpu().numpy())
    else:
        extent = resume.extent
    background = torch.tensor(c.background, dtype=torch.float32, device=device)

    optimizer = SurfelOptimizer(model, c, extent)
    stats = DensificationStats(model.num_surfels, device=device)
    order_rng = random.Random(seed)
    generator = torch.Generator(device=device).manual_seed(seed)
    stack: list[int] = []
    history: list[HistoryRecord] = []
    reports: list[DensifyReport] = []
    done = 0
    if resume is not None:
        optimizer.adam.load_state_dict(resume.adam)
        stats.grad_sum, stats.seen, stats.max_radii = (resume.stats[k].to(device) for k in ("grad_sum", "seen", "max_radii"))
        order_rng.setstate(resume.order_state)
        generator.set_state(resume.generator_state)
        stack = list(resume.stack)
        history = [HistoryRecord(h["iteration"], LossValues(**h["losses"]), h["num_surfels"]) for h in resume.history]
        reports = list(resume.reports)
        done = resume.iteration
    stopped = False
    terms: LossTerms | None = None
    last_snapshot = time.monotonic()

    for it in range(done + 1, c.iterations + 1):
        if should_stop is not None and should_stop():
            stopped = True
            break
        optimizer.set_step(it)
        if it % c.sh_increase_interval == 0:
            model.step_sh_degree()
        if not stack:
            stack = list(range(len(prepared)))
            order_rng.shuffle(stack)
        pv = prepared[stack.pop()]

        out = _render(model, pv, background, raster)
        terms = compute_losses(out, pv.view, pv.supervision, model, it, c, extent, generator)
        terms.total.backward()

        with torch.no_grad():
            if it < c.densify_until:
                # The units the 2DGS code compares densify_grad_threshold with.
                stats.accumulate(out.densification_signal(ScreenGradScale.REFERENCE_2DGS), out.radii)
                if it > c.densify_from and it % c.densification_interval == 0:
                    stats, report = densify_and_prune(
                        model, optimizer, stats, c, extent,
                        prune_large=it > c.opacity_reset_interval, generator=generator,
                    )  # fmt: skip
                    reports.append(report)
                # A reset leaves every surfel nearly transparent; one that fewer than an interval of
                # iterations follow (a short retrain on the train section's schedule) could not be
                # undone and would end training on see-through surfels.
                if it % c.opacity_reset_interval == 0 and c.iterations - it >= c.opacity_reset_interval:
                    reset_opacity(optimizer, model, c.opacity_reset_value)
            optimizer.step()
            optimizer.zero_grad()

        done = it
        if it % c.history_interval == 0 or it == c.iterations:
            record = HistoryRecord(iteration=it, losses=terms.values(), num_surfels=model.num_surfels)
            history.append(record)
            if progress is not None:
                message = f"iteration {it}/{c.iterations}: loss {record.losses.total:.4f}, {record.num_surfels} surfels"
                progress(it / c.iterations, message)
        if on_snapshot is not None and it < c.iterations and time.monotonic() - last_snapshot >= c.snapshot_interval_s:
            # Copies: the live tensors go on changing in place after this call.
            on_snapshot(TrainSnapshot(
                fingerprint=fingerprint, iteration=it, model=copy.deepcopy(model.to_state()),
                adam=copy.deepcopy(optimizer.adam.state_dict()),
                stats={"grad_sum": stats.grad_sum.clone(), "seen": stats.seen.clone(), "max_radii": stats.max_radii.clone()},
                order_state=order_rng.getstate(), generator_state=generator.get_state(), stack=tuple(stack),
                history=tuple(asdict(h) for h in history), reports=tuple(reports), extent=extent,
            ))  # fmt: skip
            last_snapshot = time.monotonic()

    last = LossValues()
    if terms is not None:
        last = terms.values()
        if not history or history[-1].iteration != done:
            history.append(HistoryRecord(iteration=done, losses=last, num_surfels=model.num_surfels))
    return TrainResult(
        model=model,
        iterations=done,
        final_losses=last,
        history=tuple(history),
        densifications=tuple(reports),
        seconds=time.perf_counter() - start,
        extent=extent,
        backend=RasterBackend(raster.backend),
        stopped=stopped,
        notes=tuple(notes),
    )
