"""Which candidate novel views get inpainted: enough unseen content, not too much, not redundant.

A view with almost nothing unseen adds little; one that is mostly unseen leaves the inpainter
too little context; one that mostly shows what a kept view already shows is a duplicate.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from g4splat_shared.camera import Camera

from g4splat.generative.config import GenerativeConfig


@dataclass(frozen=True)
class Candidate:
    """A rendered candidate view.

    Attributes:
        camera: its camera.
        depth: [H, W] rendered z-depth; NaN, inf or <= 0 where nothing was rendered.
        seen: [H, W] bool visibility mask, True = seen (kept, not inpainted).
    """

    camera: Camera
    depth: np.ndarray
    seen: np.ndarray

    def __post_init__(self) -> None:
        shape = (self.camera.height, self.camera.width)
        depth = np.asarray(self.depth, dtype=np.float64)
        seen = np.asarray(self.seen, dtype=bool)
        if depth.shape != shape or seen.shape != shape:
            raise ValueError(f"depth and seen must be {list(shape)}, got {list(depth.shape)} and {list(seen.shape)}")
        object.__setattr__(self, "depth", depth)
        object.__setattr__(self, "seen", seen)

    @property
    def valid(self) -> np.ndarray:
        """[H, W] bool: pixels with a usable depth."""
        return np.isfinite(self.depth) & (self.depth > 0)


def invisible_fraction(candidate: Candidate) -> float:
    """1 - mean(seen) over the whole image: a pixel where nothing renders is as unseen as one
    behind an unobserved voxel (counting only rendered pixels kept views that show nothing)."""
    return 1.0 - float(np.asarray(candidate.seen, dtype=bool).mean())


def covisibility(a: Candidate, b: Candidate, rel_tol: float = 0.1) -> float:
    """Share of a's valid pixels that b sees consistently.

    Each valid pixel of `a` is lifted to the world with a.depth and projected into `b`; it
    counts when it lands inside b's image (nearest pixel), in front of b, and within
    rel_tol * z_b of b's depth there, so that occluded points do not count.

    Returns:
        A share in [0, 1]; 0.0 when `a` has no valid pixel.
    """
    valid = a.valid
    n = int(valid.sum())
    if n == 0:
        return 0.0
    points = a.camera.unproject_depth(np.where(valid, a.depth, 0.0))[valid]
    uv, z = b.camera.project(points)
    front = z > 0
    u = np.round(np.where(front, uv[:, 0], -1.0)).astype(np.int64)
    v = np.round(np.where(front, uv[:, 1], -1.0)).astype(np.int64)
    inside = front & (u >= 0) & (u < b.camera.width) & (v >= 0) & (v < b.camera.height)
    target = np.full(len(points), np.nan)
    target[inside] = b.depth[v[inside], u[inside]]
    with np.errstate(invalid="ignore"):
        agree = inside & (target > 0) & (np.abs(z - target) <= rel_tol * z)
    return float(agree.sum()) / n


def select_views(candidates: Iterable[Candidate], config: GenerativeConfig, *, seed: int) -> list[int]:
    """Greedy selection of the views to inpaint.

    Candidates are taken in the given order (plane-aware cameras first, then the ellipse, as
    the released code does) and kept when their invisible fraction lies in
    [min_invisible, max_invisible] and is above zero (a fully seen view has nothing to inpaint,
    whatever min_invisible allows), and their covisibility with every view kept so far is at
    most max_covisibility, until views_per_loop are kept.

    Args:
        candidates: rendered candidates, in priority order. An iterator is read no further
            than the last view kept, so candidates rendered on demand past it never are.
        config: min_invisible, max_invisible, max_covisibility and views_per_loop are used.
        seed: part of the stage's seeded interface; the greedy pass in the given order has no
            random step, so the result does not depend on it.
    Returns:
        Indices into `candidates` of the kept views, ascending.
    """
    del seed
    kept: list[tuple[int, Candidate]] = []
    for i, candidate in enumerate(candidates):
        unseen = invisible_fraction(candidate)
        if unseen == 0.0 or not config.min_invisible <= unseen <= config.max_invisible:
            continue
        if any(covisibility(candidate, other) > config.max_covisibility for _, other in kept):
            continue
        kept.append((i, candidate))
        if len(kept) >= config.views_per_loop:
            break
    return [i for i, _ in kept]
