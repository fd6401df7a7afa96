"""Phase 2 of a loop: the candidate cameras and the visibility grid that places and masks them.

One camera per large global plane (plane-aware, G4Splat) when the planes stage ran and the
config asks for them, then the elliptical path around the scene's bounds.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Literal

import numpy as np
from g4splat_shared.camera import Camera

from g4splat.generative.config import CameraSource, MaskSource
from g4splat.generative.novel_cameras import elliptical_cameras, plane_cameras
from g4splat.generative.plane_targets import plane_targets
from g4splat.generative.reference_views import ReferenceViews
from g4splat.generative.visibility_grid import VisibilityGrid, build_visibility_grid, scene_bounds
from g4splat.job import layout
from g4splat.job.context import JobContext
from g4splat.job.layout import planes_published
from g4splat.planes.files import load_plane_depths
from g4splat.poses.up_and_scale import SceneFrame

CameraOrigin = Literal["plane", "ellipse"]
"""Which generator proposed a candidate camera (the keys of `InpaintRecord.candidates`)."""


@dataclass(frozen=True)
class CandidateCameras:
    """A loop's candidate cameras, each with its origin, and the grid that masks them.

    Attributes:
        cameras: (camera, origin) pairs, plane cameras first; grid: None when neither the
        masks nor the plane cameras need one; grid_seconds: time spent building it.
    """

    cameras: tuple[tuple[Camera, CameraOrigin], ...]
    grid: VisibilityGrid | None
    grid_seconds: float

    def origin_counts(self) -> dict[str, int]:
        """How many candidates each generator proposed (both keys always present)."""
        counts = {"plane": 0, "ellipse": 0}
        for _, origin in self.cameras:
            counts[origin] += 1
        return counts


def candidate_cameras(ctx: JobContext, loop: int, references: ReferenceViews) -> CandidateCameras:
    """Loop `loop`'s candidates; the grid, when built, is saved under `work/loop{loop}/`."""
    g = ctx.config.generative
    clock = time.perf_counter()
    depths, cameras = list(references.depths), list(references.cameras)
    lo, hi = scene_bounds(depths, cameras, g.grid_margin)
    plane_cams = g.camera_source is CameraSource.PLANES_AND_ELLIPSE and planes_published(ctx.out_dir)
    grid = None
    if g.mask_source is MaskSource.VISIBILITY or plane_cams:
        grid = build_visibility_grid(depths, cameras, g, device=ctx.config.device)
        grid.save(layout.loop_dir(ctx.out_dir, loop) / "visibility_grid.npz")
    grid_seconds = time.perf_counter() - clock
    ctx.report(0.05, "candidate cameras")

    up = SceneFrame.load(ctx.out_dir).up
    fov = g.fov_for_loop(loop - 1)
    candidates: list[tuple[Camera, CameraOrigin]] = []
    if plane_cams and grid is not None:
        candidates += [(c, "plane") for c in _plane_cameras(ctx, loop, references, grid, up, fov, lo, hi)]
    ellipse = elliptical_cameras(
        (lo + hi) / 2.0, (hi - lo) / 2.0, up, count=g.ellipse_views, width=g.width, height=g.height,
        fov_degrees=fov, config=g,
    )  # fmt: skip
    candidates += [(c, "ellipse") for c in ellipse]
    return CandidateCameras(tuple(candidates), grid, grid_seconds)


def _plane_cameras(
    ctx: JobContext,
    loop: int,
    references: ReferenceViews,
    grid: VisibilityGrid,
    up: np.ndarray,
    fov: float,
    lo: np.ndarray,
    hi: np.ndarray,
) -> list[Camera]:
    """One camera per large plane; distances are normalised by the bounds' diagonal.

    Args:
        up: [3] scene up; fov: horizontal field of view in degrees; lo, hi: [3] scene bounds.
    """
    g = ctx.config.generative
    cameras = {c.name: c for c in references.cameras}
    targets = plane_targets(
        ctx.out_dir, load_plane_depths(ctx.out_dir), cameras, max_points=g.position_candidates, seed=ctx.seed
    )
    return plane_cameras(
        targets, grid, up, width=g.width, height=g.height, fov_degrees=fov, config=g,
        scene_scale=float(np.linalg.norm(hi - lo)), seed=ctx.seed + loop,
    )  # fmt: skip
