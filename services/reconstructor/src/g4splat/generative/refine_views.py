"""Phase 4b of a loop: the generated views join the global planes (which gives them
plane-aware depth and normals as supervision) and their colours are made consistent."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from g4splat.generative.colour_consistency import consistent_colours
from g4splat.generative.generated_planes import generated_plane_view, planes_with_generated, saved_global_labels
from g4splat.generative.generated_views import GeneratedView
from g4splat.generative.new_view_depth import depth_normals
from g4splat.generative.reference_views import DepthSourceKind, ReferenceViews
from g4splat.job.context import JobContext

PlaneSupervision = dict[str, tuple[np.ndarray, np.ndarray]]
"""Per generated view name, its plane-aware depth [H, W] float32 and normals [H, W, 3]."""


def plane_supervision(ctx: JobContext, loop: int, views: Sequence[GeneratedView]) -> PlaneSupervision:
    """`views` joined to the global planes (refitted and republished), as supervision."""
    plane_views = [
        generated_plane_view(v.camera.name, v.camera, v.image, v.depth, depth_normals(v.depth, v.camera)) for v in views
    ]
    planes = planes_with_generated(
        ctx.out_dir, plane_views, ctx.config.planes, device=ctx.config.device, seed=ctx.seed + loop
    )
    ctx.note(f"loop {loop}: {len(planes)} generated views joined the global planes")
    return {name: (p.depth, p.normals) for name, p in planes.items()}


def consistent_views(
    ctx: JobContext,
    views: Sequence[GeneratedView],
    supervision: PlaneSupervision,
    references: ReferenceViews,
) -> list[GeneratedView]:
    """`views` with colours carried over from the view that sees each plane most completely;
    with planes, the generated views' and the photos' global plane labels say which."""
    names = [v.camera.name for v in views]
    reference_labels: list[np.ndarray] | None
    if supervision:
        labels = [saved_global_labels(ctx.out_dir, n) for n in names]
        reference_labels = [
            saved_global_labels(ctx.out_dir, c.name)
            if kind is DepthSourceKind.PLANES
            else np.full((c.height, c.width), -1, dtype=np.int32)
            for c, kind in zip(references.cameras, references.sources, strict=True)
        ]
    else:
        labels = [np.full(v.seen.shape, -1, dtype=np.int32) for v in views]
        reference_labels = None
    images = consistent_colours(
        [v.image for v in views],
        [supervision[n][0] if n in supervision else v.depth for n, v in zip(names, views, strict=True)],
        [v.camera for v in views],
        labels,
        [v.seen for v in views],
        reference_images=references.images,
        reference_depths=references.depths,
        reference_cameras=references.cameras,
        reference_labels=reference_labels,
    )
    return [replace(v, image=np.asarray(img, dtype=np.uint8)) for v, img in zip(views, images, strict=True)]
