"""Weight-free plane-sweep multi-view stereo (Collins 1996; Gallup et al. 2007), in PyTorch.

Per reference view: fronto-parallel planes uniform in inverse depth between the bounds the
sparse points give, each source view warped onto every plane (the plane-induced homography,
evaluated per pixel), normalised cross-correlation of grey levels over a small window (box
filters), the mean of the best-k sources per plane, winner-take-all with a parabola through the
peak for sub-plane depth, and a confidence from the peak and its ratio to the runner-up. Then a
geometric consistency check across views (reference -> source -> reference, as in MVSNet and
COLMAP's filtering) keeps depths that other views agree with.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from g4splat_shared.camera import Camera
from torch import Tensor

from g4splat.depth_init.backend import DepthEstimate, DepthKind, DepthView, Progress, no_progress
from g4splat.depth_init.config import MvsConfig
from g4splat.depth_init.resample import longer_side_size, resample_depth
from g4splat.geometry.projection import (
    backproject,
    camera_tensors,
    inside_image,
    pixel_grid,
    project,
    sample_map,
    to_grid,
)

_EPS = 1e-8
_UNSEEN = -2.0
"""NCC marker of a source that does not see a pixel on a plane (below any real NCC)."""


@dataclass(frozen=True)
class PlaneSweepResult:
    """A reference view's winner-take-all depth at the stereo resolution.

    Attributes:
        depth: [H, W] z-depth; NaN where rejected (textureless, low peak, no valid source).
        confidence: [H, W] in [0, 1]: clamp(peak, 0, 1) x (1 - cost_peak / cost_runner_up), with
            cost = (1 - NCC) / 2; 0 where depth is NaN.
        peak: [H, W] aggregated NCC at the winning plane (-1 where no source saw the pixel).
    """

    depth: Tensor
    confidence: Tensor
    peak: Tensor


def grayscale(image: np.ndarray) -> Tensor:
    """[H, W] float32 luma in [0, 1] (Rec. 601 weights) of an [H, W, 3] uint8 RGB image."""
    rgb = torch.from_numpy(np.array(image, dtype=np.float32)) / 255.0
    return rgb @ torch.tensor([0.299, 0.587, 0.114])


def resize_gray(gray: Tensor, width: int, height: int) -> Tensor:
    """[h, w] grey image area-resampled to [height, width]."""
    if tuple(gray.shape) == (height, width):
        return gray
    return F.interpolate(gray[None, None], size=(height, width), mode="area")[0, 0]


def inverse_depth_planes(near: float, far: float, count: int) -> Tensor:
    """[count] plane depths from near to far, uniform in inverse depth (float64)."""
    if not 0 < near < far:
        raise ValueError(f"need 0 < near < far, got near={near}, far={far}")
    inverse = torch.linspace(1.0 / near, 1.0 / far, count, dtype=torch.float64)
    return 1.0 / inverse


def select_sources(cameras: Sequence[Camera], reference: int, scene_depth: float, config: MvsConfig) -> list[int]:
    """Indices of the source views of `reference`, nearest first.

    A view qualifies when its optical axis is within `max_view_angle` of the reference's and its
    centre is at least `min_baseline_ratio x scene_depth` away. Nearness is the centre distance
    over `scene_depth` plus 1 - cos(angle between optical axes).

    Args:
        cameras: all views.
        reference: index of the reference view.
        scene_depth: a typical depth of the reference view (scene units).
        config: `num_sources`, `max_view_angle`, `min_baseline_ratio`.
    Returns:
        at most `num_sources` indices, never `reference`.
    """
    ref = cameras[reference]
    forward = ref.R[2]
    scored = []
    for i, cam in enumerate(cameras):
        if i == reference:
            continue
        cosine = float(np.clip(np.dot(forward, cam.R[2]), -1.0, 1.0))
        baseline = float(np.linalg.norm(cam.center - ref.center))
        if np.degrees(np.arccos(cosine)) > config.max_view_angle:
            continue
        if baseline < config.min_baseline_ratio * scene_depth:
            continue
        scored.append((baseline / scene_depth + (1.0 - cosine), i))
    return [i for _, i in sorted(scored)[: config.num_sources]]


def _box(x: Tensor, window: int) -> Tensor:
    """Box mean over window x window of [B, H, W] maps (edges: mean of the pixels inside)."""
    return F.avg_pool2d(x[:, None], window, stride=1, padding=window // 2, count_include_pad=False)[:, 0]


def plane_sweep(
    reference: Tensor,
    reference_K: Tensor,
    reference_w2c: Tensor,
    sources: Tensor,
    sources_K: Tensor,
    sources_w2c: Tensor,
    plane_depths: Tensor,
    config: MvsConfig,
) -> PlaneSweepResult:
    """Winner-take-all plane-sweep depth of one reference view.

    Args:
        reference: [H, W] grey image in [0, 1].
        reference_K: [3, 3]; reference_w2c: [4, 4].
        sources: [S, H', W'] grey source images (any common size).
        sources_K: [S, 3, 3]; sources_w2c: [S, 4, 4], for the sources at their size.
        plane_depths: [D] plane z-depths in the reference frame, uniform in inverse depth
            (as `inverse_depth_planes` gives: the sub-plane refinement interpolates the index), D >= 3.
        config: window, best_k, thresholds, plane_chunk.
    Returns:
        `PlaneSweepResult` at the reference's size.
    """
    height, width = reference.shape
    n_src, src_h, src_w = sources.shape
    window = config.window
    margin = window // 2
    uv = pixel_grid(height, width, torch.float64)
    pix = torch.cat([uv, torch.ones_like(uv[..., :1])], dim=-1)
    rays = pix @ torch.linalg.inv(reference_K.double()).T  # [H, W, 3], z = 1

    ref_mean = _box(reference[None], window)[0]
    ref_var = (_box(reference[None] ** 2, window)[0] - ref_mean**2).clamp(min=0.0)
    textured = ref_var.sqrt() >= config.min_texture_std

    R_ref = reference_w2c[:3, :3].double()
    t_ref = reference_w2c[:3, 3].double()
    k = min(config.best_k, n_src)
    volume = torch.empty((len(plane_depths), height, width), dtype=torch.float32)
    warp_terms = []
    for s in range(n_src):
        R_rel = sources_w2c[s, :3, :3].double() @ R_ref.T
        t_rel = sources_w2c[s, :3, 3].double() - R_rel @ t_ref
        K_s = sources_K[s].double()
        # A reference pixel on the plane z = d lands at (d * a + b) in the source's homogeneous pixels.
        warp_terms.append((((rays @ R_rel.T) @ K_s.T).float(), (K_s @ t_rel).float()))
    for start in range(0, len(plane_depths), config.plane_chunk):
        d = plane_depths[start : start + config.plane_chunk].float()
        per_source = []
        for s, (a, b) in enumerate(warp_terms):
            hom = d[:, None, None, None] * a[None] + b  # [Dc, H, W, 3]
            z = hom[..., 2]
            src_uv = hom[..., :2] / torch.where(z > _EPS, z, torch.ones_like(z))[..., None]
            # The whole window must fall inside the source; warps are near-similarities, so a
            # margin of half a window around the centre's position stands in for the window.
            u, v = src_uv[..., 0], src_uv[..., 1]
            seen = (z > _EPS) & (u >= margin) & (u <= src_w - 1 - margin) & (v >= margin) & (v <= src_h - 1 - margin)
            warped = F.grid_sample(
                sources[s][None, None].expand(len(d), 1, src_h, src_w),
                to_grid(src_uv, src_h, src_w),
                mode="bilinear",
                padding_mode="zeros",
                align_corners=False,
            )[:, 0]
            moments = _box(torch.cat([warped, warped**2, warped * reference[None]]), window)
            mean_j, mean_j2, mean_ij = moments.split(len(d))
            var_j = (mean_j2 - mean_j**2).clamp(min=0.0)
            ncc = (mean_ij - mean_j * ref_mean[None]) / torch.sqrt(var_j * ref_var[None] + _EPS)
            ok = seen & (var_j.sqrt() >= config.min_texture_std)
            per_source.append(torch.where(ok, ncc.clamp(-1.0, 1.0), torch.full_like(ncc, _UNSEEN)))
        best = torch.stack(per_source).topk(k, dim=0).values  # [k, Dc, H, W]
        seen_by = best > _UNSEEN
        total = torch.where(seen_by, best, torch.zeros_like(best)).sum(dim=0)
        count = seen_by.sum(dim=0)
        mean = torch.where(count > 0, total / count.clamp(min=1), torch.full_like(total, -1.0))
        volume[start : start + len(d)] = mean
    return _winner_take_all(volume, plane_depths, textured, config)


def _winner_take_all(volume: Tensor, plane_depths: Tensor, textured: Tensor, config: MvsConfig) -> PlaneSweepResult:
    n_planes = volume.shape[0]
    peak, best = volume.max(dim=0)
    lo = (best - 1).clamp(min=0)
    hi = (best + 1).clamp(max=n_planes - 1)
    c_lo = volume.gather(0, lo[None])[0]
    c_hi = volume.gather(0, hi[None])[0]
    curvature = c_lo - 2.0 * peak + c_hi
    interior = (best > 0) & (best < n_planes - 1) & (curvature < -_EPS)
    safe_curvature = torch.where(interior, curvature, -torch.ones_like(curvature))
    offset = torch.where(interior, 0.5 * (c_lo - c_hi) / safe_curvature, torch.zeros_like(peak)).clamp(-0.5, 0.5)

    inverse = 1.0 / plane_depths.to(torch.float64)
    step = (inverse[-1] - inverse[0]) / (n_planes - 1)
    inverse_depth = inverse[0] + (best.to(torch.float64) + offset.to(torch.float64)) * step
    depth = (1.0 / inverse_depth).float()

    index = torch.arange(n_planes)[:, None, None]
    far_from_peak = (index - best[None]).abs() > config.ambiguity_exclusion
    runner_up = torch.where(far_from_peak, volume, torch.full_like(volume, -1.0)).max(dim=0).values
    cost_peak = (1.0 - peak) / 2.0
    cost_runner_up = (1.0 - runner_up) / 2.0
    distinct = (1.0 - cost_peak / cost_runner_up.clamp(min=_EPS)).clamp(0.0, 1.0)
    confidence = peak.clamp(0.0, 1.0) * distinct

    keep = textured & (peak >= config.min_ncc) & (confidence > 0)
    nan = torch.full_like(depth, float("nan"))
    return PlaneSweepResult(
        depth=torch.where(keep, depth, nan),
        confidence=torch.where(keep, confidence, torch.zeros_like(confidence)),
        peak=peak,
    )


def consistent_source_counts(
    depths: Sequence[Tensor],
    K: Tensor,
    world_to_camera: Tensor,
    sources: Sequence[Sequence[int]],
    config: MvsConfig,
) -> list[Tensor]:
    """How many source depth maps agree with each pixel of each view.

    A pixel p of view r with depth d is lifted to X, projected into source s at q, lifted again
    with s's (bilinearly sampled) depth at q to X', and projected back into r at p' with depth d'.
    It agrees with s when |p' - p| <= `consistency_pixels` and |d' - d| / d <=
    `consistency_relative_depth`; pixels next to s's holes (any of the four bilinear neighbours
    NaN) do not agree.

    Args:
        depths: per view an [H_i, W_i] z-depth map, NaN where unknown.
        K: [N, 3, 3]; world_to_camera: [N, 4, 4] of the views at those sizes.
        sources: per view the indices of the views to check against.
        config: the two tolerances.
    Returns:
        per view an [H_i, W_i] int64 count (0 where the view's own depth is NaN).
    """
    counts = []
    for r, depth_r in enumerate(depths):
        h, w = depth_r.shape
        valid_r = torch.isfinite(depth_r)
        d_r = torch.where(valid_r, depth_r, torch.ones_like(depth_r)).to(torch.float64)
        X = backproject(d_r[None], K[r : r + 1].double(), world_to_camera[r : r + 1].double())[0]
        count = torch.zeros((h, w), dtype=torch.int64)
        uv_r = pixel_grid(h, w, torch.float64)
        for s in sources[r]:
            depth_s = depths[s]
            hs, ws = depth_s.shape
            uv_s, z_s = project(X, K[s].double(), world_to_camera[s].double())
            valid_s = torch.isfinite(depth_s)
            holes_free = sample_map(valid_s.double(), uv_s) > 0.999
            d_s = sample_map(torch.where(valid_s, depth_s, torch.zeros_like(depth_s)).double(), uv_s)
            ok = valid_r & (z_s > 0) & inside_image(uv_s, hs, ws) & holes_free & (d_s > 0)
            pix_s = torch.cat([uv_s, torch.ones_like(uv_s[..., :1])], dim=-1)
            cam_s = (pix_s @ torch.linalg.inv(K[s].double()).T) * d_s[..., None]
            R_s = world_to_camera[s, :3, :3].double()
            t_s = world_to_camera[s, :3, 3].double()
            X_back = (cam_s - t_s) @ R_s
            uv_back, z_back = project(X_back, K[r].double(), world_to_camera[r].double())
            pixel_error = (uv_back - uv_r).norm(dim=-1)
            depth_error = (z_back - d_r).abs() / d_r
            agree = ok & (pixel_error <= config.consistency_pixels) & (depth_error <= config.consistency_relative_depth)
            count += agree.long()
        counts.append(count)
    return counts


class MvsBackend:
    """Plane-sweep stereo over the given views; metric depth in the poses' units."""

    name = "mvs"

    def __init__(self, config: MvsConfig) -> None:
        self.config = config

    def estimate_views(self, views: Sequence[DepthView], progress: Progress = no_progress) -> list[DepthEstimate]:
        """Depth for every view, each matched against its `select_sources` neighbours.

        Raises:
            ValueError: fewer than two views, or no view with a depth range.
        """
        if len(views) < 2:
            raise ValueError(f"multi-view stereo needs at least two views, got {len(views)}")
        ranges = [v.depth_range for v in views if v.depth_range is not None]
        if not ranges:
            raise ValueError("multi-view stereo needs a depth range (sparse points) for at least one view")
        fallback = (min(r[0] for r in ranges), max(r[1] for r in ranges))
        config = self.config
        stereo_cameras, grays = [], []
        for view in views:
            w, h = longer_side_size(view.camera.width, view.camera.height, config.resolution)
            stereo_cameras.append(view.camera.resized(w, h))
            grays.append(resize_gray(grayscale(view.image), w, h))
        K, w2c = camera_tensors(stereo_cameras, torch.float64)
        results, source_lists = [], []
        for r, view in enumerate(views):
            progress(r / len(views), f"plane sweep: {view.camera.name}")
            near, far = view.depth_range or fallback
            sources = select_sources(stereo_cameras, r, float(np.sqrt(near * far)), config)
            source_lists.append(sources)
            if not sources:
                h, w = grays[r].shape
                nothing = torch.full((h, w), float("nan"))
                unmatched = PlaneSweepResult(depth=nothing, confidence=torch.zeros(h, w), peak=torch.full((h, w), -1.0))
                results.append(unmatched)
                continue
            if len({tuple(grays[s].shape) for s in sources}) != 1:
                raise ValueError("the source views of one reference must share an image size")
            source_grays = torch.stack([grays[s] for s in sources])
            planes = inverse_depth_planes(near, far, config.num_planes)
            results.append(plane_sweep(grays[r], K[r], w2c[r], source_grays, K[sources], w2c[sources], planes, config))
        depths = [res.depth for res in results]
        if config.min_consistent_sources > 0:
            progress(1.0, "geometric consistency")
            counts = consistent_source_counts(depths, K, w2c, source_lists, config)
            depths = [
                torch.where(c >= config.min_consistent_sources, d, torch.full_like(d, float("nan")))
                for d, c in zip(depths, counts)
            ]
        estimates = []
        for view, depth, res in zip(views, depths, results):
            full_depth, full_conf = resample_depth(depth, res.confidence, view.camera.width, view.camera.height)
            estimates.append(
                DepthEstimate(values=full_depth.numpy(), kind=DepthKind.DEPTH, confidence=full_conf.numpy())
            )
        return estimates
