"""Depth and normals of an inpainted view: rendered where the model saw it, estimated elsewhere.

G4Splat Sec. 3.2: a generated view's seen pixels keep the depth rendered from the trained
surfels; its inpainted pixels take a depth estimate aligned (scale and shift in disparity) to
that rendered depth. The estimate comes from the backend the depth_init stage uses: Depth
Anything V2 when its weights are configured, else our plane-sweep stereo with each generated
view as reference and the other generated views and the training photos as sources.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from g4splat_shared.camera import Camera

from g4splat.depth_init.backend import DepthView
from g4splat.depth_init.config import DepthInitConfig, MvsConfig

MIN_ALIGNMENT_PIXELS = 100
"""Fewer seen pixels with both depths than this: the alignment is not trusted (None)."""
REFIT_ROUNDS = 2
OUTLIER_FACTOR = 3.0
"""After each fit, pixels whose relative disparity residual exceeds this x the median residual
are dropped and the fit repeated (`REFIT_ROUNDS` times): a stereo estimate's few wrong matches
would otherwise bias the scale and shift that carry it into the unseen pixels."""


def _valid(depth: np.ndarray) -> np.ndarray:
    return np.isfinite(depth) & (depth > 0)


def _affine_fit(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Least-squares (s, b) of y ~ s x + b over [M] values; the scale alone when x is constant."""
    mean_x, mean_y = float(x.mean()), float(y.mean())
    var_x = float(np.mean((x - mean_x) ** 2))
    if var_x <= 1e-12 * mean_x**2:
        return mean_y / mean_x, 0.0
    scale = float(np.mean((x - mean_x) * (y - mean_y))) / var_x
    return scale, mean_y - scale * mean_x


def align_disparity(
    source_depth: np.ndarray,
    target_depth: np.ndarray,
    mask: np.ndarray,
    *,
    min_pixels: int = MIN_ALIGNMENT_PIXELS,
    refit_rounds: int = REFIT_ROUNDS,
) -> np.ndarray | None:
    """`source_depth` mapped to `target_depth` by an affine fit in disparity.

    Solves min_{s, b} sum over the mask of (s / source + b - 1 / target)^2 in closed form, the
    MiDaS alignment (a relative estimate is affine in inverse depth). When the source disparity
    is constant on the mask (a fronto-parallel wall) the shift is not identifiable and the fit is
    the scale alone. The fit is repeated without outliers (`OUTLIER_FACTOR`).

    Args:
        source_depth: [H, W] depth to align (or 1 / disparity of a relative estimate); NaN or
            <= 0 where unknown.
        target_depth: [H, W] reference depth; NaN or <= 0 where unknown.
        mask: [H, W] bool pixels the fit may use (where both depths are valid).
        min_pixels: fewer usable pixels than this: None.
        refit_rounds: outlier-trimmed refits after the first fit (0: plain least squares).
    Returns:
        [H, W] float32 aligned depth, NaN where the source is unknown or the aligned disparity is
        not positive; None when too few pixels or the scale is not positive.
    """
    source = np.asarray(source_depth, dtype=np.float64)
    target = np.asarray(target_depth, dtype=np.float64)
    ok = np.asarray(mask, dtype=bool) & _valid(source) & _valid(target)
    if ok.sum() < min_pixels:
        return None
    x = 1.0 / source[ok]
    y = 1.0 / target[ok]
    scale, shift = _affine_fit(x, y)
    for _ in range(refit_rounds):
        residual = np.abs(scale * x + shift - y) / y
        keep = residual <= OUTLIER_FACTOR * max(float(np.median(residual)), 1e-9)
        if keep.sum() < min_pixels or keep.all():
            break
        x, y = x[keep], y[keep]
        scale, shift = _affine_fit(x, y)
    if not scale > 0:
        return None
    source_ok = _valid(source)
    with np.errstate(divide="ignore", invalid="ignore"):
        disparity = scale / np.where(source_ok, source, 1.0) + shift
        aligned = np.where(source_ok & (disparity > 0), 1.0 / disparity, np.nan)
    return aligned.astype(np.float32)


def completed_depth(rendered_depth: np.ndarray, seen: np.ndarray, estimate: np.ndarray | None) -> np.ndarray:
    """A generated view's depth: rendered where seen, the aligned estimate elsewhere.

    Args:
        rendered_depth: [H, W] z-depth rendered from the trained surfels (NaN or <= 0 unknown).
        seen: [H, W] bool, True where the visibility mask kept the render.
        estimate: [H, W] depth estimate (`estimate_generated_depth`), or None.
    Returns:
        [H, W] float32: rendered depth on seen pixels with a valid render; elsewhere the estimate
        aligned on those pixels (`align_disparity`); NaN where neither is known, never 0.
    """
    rendered = np.asarray(rendered_depth, dtype=np.float32)
    known = np.asarray(seen, dtype=bool) & _valid(rendered)
    out = np.where(known, rendered, np.nan).astype(np.float32)
    if estimate is None:
        return out
    aligned = align_disparity(estimate, rendered, known)
    if aligned is None:
        return out
    fill = ~known & _valid(aligned)
    out[fill] = aligned[fill]
    return out


def depth_normals(depth: np.ndarray, camera: Camera) -> np.ndarray:
    """Camera-frame unit normals of a z-depth map by central differences.

    The cross product of the unprojected points' horizontal and vertical central differences
    (`g4splat.geometry.depth.normals_from_depth`, the 2DGS `depth_to_normal`), flipped to face
    the camera.

    Args:
        depth: [H, W] z-depth at `camera`'s size; NaN or <= 0 where unknown.
        camera: its camera (K is used).
    Returns:
        [H, W, 3] float32 unit normals; NaN on the border and wherever the pixel or one of its
        four neighbours has no depth.
    """
    import torch

    from g4splat.geometry.depth import normals_from_depth

    if depth.shape != (camera.height, camera.width):
        raise ValueError(f"depth must be [{camera.height}, {camera.width}], got {list(depth.shape)}")
    d = torch.from_numpy(np.asarray(depth, dtype=np.float64))
    valid = torch.isfinite(d) & (d > 0)
    normals, ok = normals_from_depth(d, torch.from_numpy(camera.K), valid)
    out = normals.numpy().astype(np.float32)
    out[~ok.numpy()] = np.nan
    return out


def rendered_depth_range(depth: np.ndarray, seen: np.ndarray, config: MvsConfig) -> tuple[float, float] | None:
    """(near, far) for a sweep: the `range_percentiles` of the seen pixels' rendered depth,
    widened by `range_margin` (as the depth_init stage widens its sparse points' range); None
    without a seen pixel."""
    values = depth[np.asarray(seen, dtype=bool) & _valid(depth)]
    if len(values) == 0:
        return None
    lo, hi = np.percentile(values, config.range_percentiles)
    near = float(lo) * (1.0 - config.range_margin)
    far = float(hi) * (1.0 + config.range_margin)
    if far <= near:
        far = near * (1.0 + 2.0 * config.range_margin) + 1e-6
    return near, far


def sweep_references(views: Sequence[DepthView], references: int, config: MvsConfig) -> list[np.ndarray]:
    """Plane-sweep depth of the first `references` views, each matched against the best
    `select_sources` of all the views.

    The depth_init backend checks every depth against its sources' depth maps; here the sources
    include photos with no stereo depth of their own, and an inpainted region is by nature what
    the photos do not show, so the estimate keeps the sweep's own tests (texture, NCC peak,
    ambiguity) and the alignment on the seen pixels is the check.

    Args:
        views: the references first, then the other source views; each with a depth range or
            None (then the union of the others' ranges).
        references: how many leading views are references.
        config: the stereo settings of depth_init.
    Returns:
        per reference an [H, W] float32 z-depth at its image size, NaN where rejected.
    Raises:
        ValueError: no view has a depth range.
    """
    import torch

    from g4splat.depth_init.mvs import grayscale, inverse_depth_planes, plane_sweep, resize_gray, select_sources
    from g4splat.depth_init.resample import longer_side_size, resample_depth
    from g4splat.geometry.projection import camera_tensors

    ranges = [v.depth_range for v in views if v.depth_range is not None]
    if not ranges:
        raise ValueError("plane-sweep stereo needs a depth range for at least one view")
    fallback = (min(r[0] for r in ranges), max(r[1] for r in ranges))
    cameras, grays = [], []
    for view in views:
        w, h = longer_side_size(view.camera.width, view.camera.height, config.resolution)
        cameras.append(view.camera.resized(w, h))
        grays.append(resize_gray(grayscale(view.image), w, h))
    out = []
    for r in range(references):
        view = views[r]
        near, far = view.depth_range or fallback
        sources = select_sources(cameras, r, float(np.sqrt(near * far)), config)
        if not sources:
            out.append(np.full((view.camera.height, view.camera.width), np.nan, dtype=np.float32))
            continue
        # The sweep wants one source size: sources are resampled to the first one's, with
        # their intrinsics scaled to match.
        sh, sw = grays[sources[0]].shape
        source_cameras = [cameras[s].resized(sw, sh) for s in sources]
        source_grays = torch.stack([resize_gray(grays[s], sw, sh) for s in sources])
        K_ref, w2c_ref = camera_tensors([cameras[r]], torch.float64)
        K_src, w2c_src = camera_tensors(source_cameras, torch.float64)
        planes = inverse_depth_planes(near, far, config.num_planes)
        result = plane_sweep(grays[r], K_ref[0], w2c_ref[0], source_grays, K_src, w2c_src, planes, config)
        depth, _ = resample_depth(result.depth, result.confidence, view.camera.width, view.camera.height)
        out.append(depth.numpy().astype(np.float32))
    return out


def estimate_generated_depth(
    images: Sequence[np.ndarray],
    cameras: Sequence[Camera],
    rendered_depths: Sequence[np.ndarray],
    seen: Sequence[np.ndarray],
    depth_init: DepthInitConfig,
    *,
    device: str = "cpu",
    reference_images: Sequence[np.ndarray] = (),
    reference_cameras: Sequence[Camera] = (),
    note: Callable[[str], None] | None = None,
) -> list[np.ndarray | None]:
    """A depth estimate per generated view, to be aligned by `completed_depth`.

    The backend is the depth_init stage's (`resolve_backend(depth_init)`): Depth Anything
    V2 per view when its weights are configured (its disparity returned as 1 / disparity, depth
    up to the affine disparity map the alignment fits), else plane-sweep stereo
    (`sweep_references`) with each generated view as reference and the other generated views
    and the training photos as sources, its depth range from the view's seen rendered depth.

    Args:
        images: per generated view [H, W, 3] uint8 RGB (inpainted).
        cameras: their cameras; rendered_depths: [H, W] depths rendered from the surfels;
            seen: [H, W] bool visibility masks.
        depth_init: the depth_init stage's section; device: where a network runs.
        reference_images, reference_cameras: the training photos and their cameras (stereo
            sources; unused by a monocular backend).
        note: receives one line saying which backend ran and how many estimates are usable.
    Returns:
        per view an [H, W] float32 depth estimate, or None where it cannot be aligned to the
        view's seen pixels (too few valid pixels there, or a non-positive scale).
    """
    from g4splat.depth_init.mvs import MvsBackend
    from g4splat.depth_init.select import resolve_backend

    if not len(images) == len(cameras) == len(rendered_depths) == len(seen):
        raise ValueError("images, cameras, rendered_depths and seen must have one entry per generated view")
    if len(reference_images) != len(reference_cameras):
        raise ValueError("reference_images and reference_cameras must have the same length")
    if not images:
        return []
    resolved = resolve_backend(depth_init, device=device)
    mvs = depth_init.mvs
    generated = [
        DepthView(image=np.asarray(img), camera=cam, depth_range=rendered_depth_range(depth, mask, mvs))
        for img, cam, depth, mask in zip(images, cameras, rendered_depths, seen)
    ]
    raw: list[np.ndarray | None]
    if isinstance(resolved.backend, MvsBackend):
        sources = [DepthView(image=np.asarray(i), camera=c) for i, c in zip(reference_images, reference_cameras)]
        if any(v.depth_range is not None for v in generated):
            raw = list(sweep_references(generated + sources, len(generated), mvs))
        else:
            raw = [None] * len(generated)  # no seen pixel anywhere: no depth range to sweep
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            raw = [
                np.where(e.disparity() > 0, 1.0 / e.disparity(), np.nan).astype(np.float32)
                for e in resolved.backend.estimate_views(generated)
            ]
    usable: list[np.ndarray | None] = []
    for estimate, depth, mask in zip(raw, rendered_depths, seen):
        known = np.asarray(mask, dtype=bool) & _valid(np.asarray(depth))
        aligned = None if estimate is None else align_disparity(estimate, depth, known)
        usable.append(estimate if aligned is not None else None)
    if note is not None:
        count = sum(u is not None for u in usable)
        note(f"generated-view depth by {resolved.backend.name}: {count} of {len(usable)} views usable")
    return usable
