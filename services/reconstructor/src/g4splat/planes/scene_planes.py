"""The planes of a set of views: masks -> scene points -> global planes -> RANSAC fits -> depth.

This is the one API the planes stage and the generative loop both use. Views are added by
calling `fit_scene_planes` again with every view (old and new) and the `previous` membership
saved by the last call: global plane ids persist and new surfaces get new ids.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from g4splat_shared.camera import Camera

from g4splat.planes.association import view_local_planes
from g4splat.planes.config import PlanesConfig
from g4splat.planes.global_planes import GlobalPlane, GlobalPlanes, PlaneRef, SavedMembership, merge_planes
from g4splat.planes.near_measured import with_near_measured
from g4splat.planes.plane_depth import DepthSource, PlaneAwareDepth, plane_aware_depth
from g4splat.planes.plane_masks import PlaneMasks, plane_masks
from g4splat.planes.ransac_fit import Plane, ransac_plane
from g4splat.planes.segmentation import Segmenter, colour_regions


@dataclass(frozen=True)
class PlaneView:
    """One view as the planes see it.

    Attributes:
        name: image name (stable across loops; the key of plane memberships).
        camera: its pinhole camera; every map below is at its resolution.
        image: [H, W, 3] uint8 RGB.
        depth: [H, W] z-depth the planes are measured on (chart depth for input views, rendered
            depth for generated ones); NaN or <= 0 where unknown.
        normals: [H, W, 3] camera-frame unit normals; NaN where unknown.
        visible_views: [H, W] int, how many views see each pixel's point, itself included.
        initial_depth: [H, W] initial (monocular / stereo) depth, or None.
        observed: [H, W] bool, False where `depth` was interpolated rather than measured (a
            chart's filled holes); such pixels never feed a plane fit. None: all observed.
    """

    name: str
    camera: Camera
    image: np.ndarray
    depth: np.ndarray
    normals: np.ndarray
    visible_views: np.ndarray
    initial_depth: np.ndarray | None = None
    observed: np.ndarray | None = None

    def __post_init__(self) -> None:
        h, w = self.camera.height, self.camera.width
        for label, array, shape in (
            ("image", self.image, (h, w, 3)),
            ("depth", self.depth, (h, w)),
            ("normals", self.normals, (h, w, 3)),
            ("visible_views", self.visible_views, (h, w)),
        ):
            if tuple(array.shape) != shape:
                raise ValueError(f"view {self.name!r}: {label} must be {list(shape)}, got {list(array.shape)}")
        for label, array in (("initial_depth", self.initial_depth), ("observed", self.observed)):
            if array is not None and array.shape != (h, w):
                raise ValueError(f"view {self.name!r}: {label} must be [{h}, {w}]")


@dataclass(frozen=True)
class FittedPlane:
    """A global plane after the fit.

    Attributes:
        id, members: as in GlobalPlane.
        plane: RANSAC + regularised refit; the merge's least-squares plane when not `fitted`.
        fitted: whether enough multi-view points supported a fit; only fitted planes give depth.
        fit_points: points the fit used; inliers: of those, within the residual.
        area: support area in square scene units (occupied cells of the inliers on the plane).
    """

    id: int
    members: tuple[PlaneRef, ...]
    plane: Plane
    fitted: bool
    fit_points: int
    inliers: int
    area: float

    @property
    def views(self) -> tuple[str, ...]:
        return tuple(sorted({m.view for m in self.members}))


@dataclass(frozen=True)
class ScenePlanes:
    """Every plane of a set of views.

    Attributes:
        planes: fitted global planes by id.
        membership: the merge state to pass as `previous` when views are added.
        unit_scale: scene units per metre of the thresholds used.
    """

    planes: tuple[FittedPlane, ...]
    membership: GlobalPlanes
    unit_scale: float

    def view_planes(self, view: str) -> dict[int, Plane]:
        """Local id -> fitted world plane, for the fitted planes `view` holds."""
        return {m.local_id: p.plane for p in self.planes if p.fitted for m in p.members if m.view == view}

    def global_ids(self, view: str) -> dict[int, int]:
        """Local id -> global id, for every plane of `view`."""
        return {m.local_id: p.id for p in self.planes for m in p.members if m.view == view}


def detect_planes(view: PlaneView, segmenter: Segmenter, config: PlanesConfig, *, seed: int) -> PlaneMasks:
    """The 2D plane masks of one view (normal clusters cut by the segmenter's instances)."""
    instances = segmenter.segment(view.image, view.normals)
    return plane_masks(view.normals, instances, config.normal_clusters, seed=seed)


def scene_points(views: Sequence[PlaneView], per_view: int) -> np.ndarray:
    """[N, 3] world points: each view's valid depth pixels on a regular stride, at most
    `per_view` each, concatenated in view order."""
    chunks = []
    for view in views:
        ok = np.isfinite(view.depth) & (view.depth > 0)
        stride = max(1, int(np.ceil(np.sqrt(ok.sum() / per_view)))) if ok.any() else 1
        grid = np.zeros_like(ok)
        grid[::stride, ::stride] = True
        lifted = view.camera.unproject_depth(np.where(ok, view.depth, 0.0).astype(np.float64))
        chunks.append(lifted[ok & grid])
    return np.concatenate(chunks) if chunks else np.zeros((0, 3))


@dataclass(frozen=True)
class _LiftedView:
    """A view's pixels usable for fitting (observed, multi-view, valid depth), lifted to world points."""

    points: np.ndarray
    labels: np.ndarray

    @classmethod
    def of(cls, view: PlaneView, masks: PlaneMasks, min_views: int) -> _LiftedView:
        ok = np.isfinite(view.depth) & (view.depth > 0) & (view.visible_views >= min_views) & (masks.labels >= 0)
        if view.observed is not None:
            ok &= view.observed
        lifted = view.camera.unproject_depth(np.where(ok, view.depth, 0.0).astype(np.float64))
        return cls(points=lifted[ok], labels=masks.labels[ok])


def _fit_points(
    plane: GlobalPlane,
    lifted: Mapping[str, _LiftedView],
    masks: Mapping[str, PlaneMasks],
    views: Mapping[str, PlaneView],
    config: PlanesConfig,
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    points, normals = [], []
    for ref in plane.members:
        mine = lifted[ref.view].points[lifted[ref.view].labels == ref.local_id]
        if len(mine) < config.fit.min_points:
            continue
        points.append(mine)
        normals.append(views[ref.view].camera.R.T @ masks[ref.view].normals[ref.local_id])
    return points, normals


def support_area(points: np.ndarray, plane: Plane, cell: float) -> float:
    """Area covered by `points` [N, 3] on `plane`: occupied cells of side `cell` in the plane's
    2D coordinates, times cell^2."""
    if len(points) == 0:
        return 0.0
    helper = np.array([1.0, 0.0, 0.0]) if abs(plane.normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(plane.normal, helper)
    u /= np.linalg.norm(u)
    v = np.cross(plane.normal, u)
    uv = np.floor(np.stack([(points - plane.centroid) @ u, (points - plane.centroid) @ v], 1) / cell).astype(np.int64)
    return float(len(np.unique(uv, axis=0)) * cell * cell)


AREA_CELL_M = 0.02
"""Cell side (metres, times the unit scale) of `support_area`."""


def fit_plane(
    plane: GlobalPlane,
    views: Mapping[str, PlaneView],
    masks: Mapping[str, PlaneMasks],
    config: PlanesConfig,
    *,
    unit_scale: float,
    seed: int,
    lifted: Mapping[str, _LiftedView] | None = None,
) -> FittedPlane:
    """RANSAC on the members' multi-view pixels, refitted toward the members' mean normal.

    `lifted` caches each view's usable pixels across planes (built here when None)."""
    fit = config.fit
    if lifted is None:
        names = {m.view for m in plane.members}
        lifted = {n: _LiftedView.of(views[n], masks[n], fit.min_views) for n in names}
    points, normals = _fit_points(plane, lifted, masks, views, config)
    total = sum(len(p) for p in points)
    if total < max(3, fit.min_points):
        return FittedPlane(plane.id, plane.members, plane.plane, False, total, 0, 0.0)
    cloud = np.concatenate(points)
    rng = np.random.default_rng([seed, plane.id])
    if len(cloud) > fit.max_points:
        cloud = cloud[rng.choice(len(cloud), fit.max_points, replace=False)]
    prior = np.sum(normals, axis=0)
    prior /= max(np.linalg.norm(prior), 1e-12)
    result = ransac_plane(
        cloud,
        residual=fit.residual * unit_scale,
        trials=fit.trials,
        seed=int(rng.integers(2**31)),
        prior_normal=prior,
        prior_weight=fit.normal_prior_weight,
        refit_rounds=fit.refit_rounds,
        score_points=fit.score_points,
    )
    inliers = cloud[result.inliers]
    area = support_area(inliers, result.plane, AREA_CELL_M * unit_scale)
    return FittedPlane(plane.id, plane.members, result.plane, True, len(cloud), len(inliers), area)


def fit_scene_planes(
    views: Sequence[PlaneView],
    masks: Mapping[str, PlaneMasks],
    config: PlanesConfig,
    *,
    unit_scale: float,
    seed: int,
    previous: SavedMembership | None = None,
    progress: Callable[[float, str], None] | None = None,
) -> ScenePlanes:
    """Merge the views' local planes into global planes and fit each one.

    Args:
        views: every view (old and new), in a fixed order; new views are merged after the
            planes of `previous`.
        masks: view name -> its plane masks (`detect_planes`).
        config: the planes config.
        unit_scale: metre thresholds are multiplied by this.
        seed: seeds the RANSAC of every plane (with its id).
        previous: the merge state of an earlier call, or None.
        progress: called with (fraction, message).
    """
    report = progress or (lambda fraction, message: None)
    by_name = {v.name: v for v in views}
    points = scene_points(views, config.merge.points_per_view)
    local = []
    for i, view in enumerate(views):
        report(0.5 * i / max(len(views), 1), f"associate {view.name}")
        local += view_local_planes(
            view.name,
            view.camera,
            view.depth,
            masks[view.name].labels,
            points,
            depth_tolerance=config.merge.depth_tolerance,
        )
    membership = merge_planes(local, points, config.merge, unit_scale=unit_scale, previous=previous)
    lifted = {v.name: _LiftedView.of(v, masks[v.name], config.fit.min_views) for v in views}
    fitted = []
    for i, plane in enumerate(membership.planes):
        report(0.5 + 0.5 * i / max(len(membership.planes), 1), f"fit plane {plane.id}")
        fitted.append(fit_plane(plane, by_name, masks, config, unit_scale=unit_scale, seed=seed, lifted=lifted))
    return ScenePlanes(planes=tuple(fitted), membership=membership, unit_scale=unit_scale)


def view_plane_depth(view: PlaneView, masks: PlaneMasks, planes: ScenePlanes, config: PlanesConfig) -> PlaneAwareDepth:
    """The plane-aware depth and normals of one view (see `plane_aware_depth`), its FILLED
    pixels near measured ones on the same surface relabelled (`planes.near_measured`)."""
    c = config.depth
    depth = plane_aware_depth(
        labels=masks.labels,
        local_planes=planes.view_planes(view.name),
        K=view.camera.K,
        world_to_camera=view.camera.world_to_camera,
        chart_depth=view.depth,
        chart_normals=view.normals,
        initial_depth=view.initial_depth,
        visible_views=view.visible_views,
        min_visible_views=c.min_visible_views,
        min_ray_cosine=c.min_ray_cosine,
        max_depth_ratio=c.max_depth_ratio,
        min_alignment_pixels=c.min_alignment_pixels,
        observed=view.observed,
    )
    if c.near_measured_distance <= 0 or not (depth.source == DepthSource.FILLED).any():
        return depth
    regions = colour_regions(view.image, config.superpixel, c.near_measured_superpixel_scale)
    return with_near_measured(
        depth,
        regions,
        max_distance=c.near_measured_distance * max(depth.source.shape),
        min_share=c.near_measured_min_share,
        min_pixels=c.near_measured_min_pixels,
    )
