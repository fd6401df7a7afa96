"""Colour consistency of the generated views: one source of colour per surface.

An inpainter paints each view on its own, so the same wall comes back in a different colour
cast from every view, and training on them averages the casts into mush. G4Splat makes them
agree through the geometry: each global plane takes the colours of the one view that sees it
most completely, carried to the other views by depth projection; the rest of the scene takes
the colours of the first view that sees it, the input photos first.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from g4splat_shared.camera import Camera

NO_PLANE = -1


@dataclass(frozen=True)
class _View:
    image: np.ndarray
    depth: np.ndarray
    camera: Camera
    labels: np.ndarray
    generated: bool


@dataclass(frozen=True)
class Correspondence:
    """Where one view's pixels land in another view.

    Attributes:
        consistent: [H, W] bool, the pixel's point projects inside the other view with a depth
            within the tolerance of the other view's depth there.
        colour: [H, W, 3] float32 the other view's colour at that projection (bilinear);
            meaningful where `consistent`.
    """

    consistent: np.ndarray
    colour: np.ndarray


def correspondence(
    depth: np.ndarray,
    camera: Camera,
    other_image: np.ndarray,
    other_depth: np.ndarray,
    other_camera: Camera,
    rel_tol: float,
) -> Correspondence:
    """Project a view's pixels into another view and test them against its depth.

    Args:
        depth: [H, W] z-depth of the view (NaN or <= 0 unknown); camera: its camera.
        other_image: [H', W', 3] uint8; other_depth: [H', W'] z-depth; other_camera: its camera.
        rel_tol: accepted |z - other depth| / other depth at the (nearest) pixel hit.
    Returns:
        Correspondence at the view's size.
    """
    ok = np.isfinite(depth) & (depth > 0)
    points = camera.unproject_depth(np.where(ok, depth, 1.0).astype(np.float64)).reshape(-1, 3)
    uv, z = other_camera.project(points)
    h, w = other_depth.shape
    u = np.round(np.nan_to_num(uv[:, 0], nan=-1.0)).astype(np.int64)
    v = np.round(np.nan_to_num(uv[:, 1], nan=-1.0)).astype(np.int64)
    inside = ok.reshape(-1) & (z > 0) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    hit = np.full(len(z), np.nan)
    hit[inside] = other_depth[v[inside], u[inside]]
    with np.errstate(invalid="ignore"):
        consistent = inside & (hit > 0) & (np.abs(z - hit) <= rel_tol * hit)
    maps = np.nan_to_num(uv, nan=-1.0).astype(np.float32).reshape(depth.shape + (2,))
    colour = cv2.remap(
        other_image.astype(np.float32), maps[..., 0], maps[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )
    return Correspondence(consistent=consistent.reshape(depth.shape), colour=colour)


def plane_sources(labels: Sequence[np.ndarray]) -> dict[int, int]:
    """Global plane id -> index of the view with the most pixels of it (the earlier on ties).

    Args:
        labels: per view an [H, W] int map of global plane ids, negative where none.
    """
    best: dict[int, tuple[int, int]] = {}
    for index, view_labels in enumerate(labels):
        ids, counts = np.unique(view_labels[view_labels >= 0], return_counts=True)
        for plane_id, count in zip(ids.tolist(), counts.tolist()):
            if plane_id not in best or count > best[plane_id][0]:
                best[plane_id] = (count, index)
    return {plane_id: index for plane_id, (_, index) in best.items()}


def consistent_colours(
    images: Sequence[np.ndarray],
    depths: Sequence[np.ndarray],
    cameras: Sequence[Camera],
    plane_labels: Sequence[np.ndarray],
    seen: Sequence[np.ndarray],
    *,
    reference_images: Sequence[np.ndarray],
    reference_depths: Sequence[np.ndarray],
    reference_cameras: Sequence[Camera],
    reference_labels: Sequence[np.ndarray] | None = None,
    rel_tol: float = 0.1,
) -> list[np.ndarray]:
    """The generated views' colours made to agree with each other and with the photos.

    Views are ordered inputs first, then the generated views in the given order. A pixel's
    point is seen consistently by another view when it projects inside it at a depth within
    `rel_tol` of that view's depth (`correspondence`). For each generated view:

    - pixels of a global plane take the colours of the plane's source view (`plane_sources`:
      the view, input or generated, with the most pixels of it) where that view sees them;
      the source view keeps its own colours on its plane;
    - every other pixel takes the colours of the first view in the order that sees it
      consistently; a generated view comes before itself only after the inputs and the
      generated views before it, so pixels no earlier view sees keep their own colour.

    Seen pixels (the inpainter kept the render there) show the model fitted to the photos, so
    only a photo recolours them: a generated view's cast would replace those colours with
    hallucinated ones. Earlier generated views lend their already corrected colours.

    Args:
        images: per generated view [H, W, 3] uint8 RGB.
        depths: their [H, W] z-depth (`completed_depth`; NaN where unknown).
        cameras: their cameras.
        plane_labels: their [H, W] int global plane ids, negative where no plane.
        seen: their [H, W] bool visibility masks.
        reference_images, reference_depths, reference_cameras: the input photos, their depth
            (plane-aware or rendered; NaN where unknown) and cameras.
        reference_labels: the photos' global plane ids, so that a photo can be a plane's source;
            None: photos hold no planes (they still colour what they see).
        rel_tol: relative depth tolerance of a correspondence.
    Returns:
        per generated view an [H, W, 3] uint8 image.
    """
    n_ref = len(reference_images)
    if not len(reference_depths) == len(reference_cameras) == n_ref:
        raise ValueError("reference_images, reference_depths and reference_cameras must have the same length")
    if not len(images) == len(depths) == len(cameras) == len(plane_labels) == len(seen):
        raise ValueError("images, depths, cameras, plane_labels and seen must have one entry per generated view")
    if reference_labels is None:
        reference_labels = [np.full(np.asarray(d).shape, NO_PLANE) for d in reference_depths]
    views = [
        _View(np.asarray(img), np.asarray(d, dtype=np.float64), cam, np.asarray(lab), False)
        for img, d, cam, lab in zip(reference_images, reference_depths, reference_cameras, reference_labels)
    ] + [
        _View(np.asarray(img), np.asarray(d, dtype=np.float64), cam, np.asarray(lab), True)
        for img, d, cam, lab in zip(images, depths, cameras, plane_labels)
    ]
    sources = plane_sources([v.labels for v in views])
    results: list[np.ndarray] = []
    for i, view in enumerate(views[n_ref:]):
        index = n_ref + i
        kept = np.asarray(seen[i], dtype=bool)
        colours = view.image.astype(np.float32)
        done = np.zeros(view.depth.shape, dtype=bool)
        cache: dict[int, Correspondence] = {}

        def towards(j: int, view: _View = view, cache: dict[int, Correspondence] = cache) -> Correspondence:
            if j not in cache:
                # Earlier generated views lend their corrected colours; the source views of
                # planes never change on their planes, so the order does not matter there.
                image = results[j - n_ref] if j >= n_ref and j - n_ref < len(results) else views[j].image
                cache[j] = correspondence(view.depth, view.camera, image, views[j].depth, views[j].camera, rel_tol)
            return cache[j]

        for plane_id in np.unique(view.labels[view.labels >= 0]).tolist():
            mask = view.labels == plane_id
            source = sources[plane_id]
            if source == index:
                done |= mask
                continue
            match = towards(source)
            take = mask & match.consistent
            if views[source].generated:
                take &= ~kept
            colours[take] = match.colour[take]
            done |= take
        for j in range(index):
            match = towards(j)
            take = ~done & match.consistent
            if views[j].generated:
                take &= ~kept
            colours[take] = match.colour[take]
            done |= take
        results.append(np.clip(np.round(colours), 0, 255).astype(np.uint8))
    return results
