"""Per-pixel surface orientation of one view by line sweeping (Lee, Hebert and Kanade, CVPR 2009).

A plane whose normal is the frame axis k holds lines along the two other axes i and j. A segment
of class i that lies on such a plane stays on it when it is moved along direction j: in the
image, each end slides along its line to the vanishing point of j and the moved segment keeps
pointing at the vanishing point of i. The sweep stops where its leading edge meets a segment of
class k (a crease or an occluding edge: lines along k do not lie on the plane) or leaves the
image. A pixel is given normal k where the sweeps of i-segments along j and of j-segments along
i both reach it (one of them alone also covers, for instance, the wall above a floor-wall
crease); pixels two orientations claim, or none, stay unknown. Superpixels then cut the map:
each takes its majority orientation where enough of it is labelled.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from g4splat.layout.segments import Segments


class Orientation(IntEnum):
    """What a pixel of the layout shows (stored as uint8)."""

    UNKNOWN = 0
    FLOOR = 1
    """Normal along up, seen from above (the pixel's ray points down)."""
    CEILING = 2
    """Normal along up, seen from below."""
    WALL_X = 3
    """Vertical, normal along the frame's x axis."""
    WALL_Y = 4
    """Vertical, normal along the frame's y axis."""


WALLS = (Orientation.WALL_X, Orientation.WALL_Y)


def wall_axis(label: Orientation) -> int:
    """Frame axis (0 x, 1 y) of a wall label's normal."""
    return 0 if label is Orientation.WALL_X else 1


@dataclass(frozen=True)
class OrientationMap:
    """One view's orientation.

    Attributes:
        swept: [H, W] uint8 Orientation of the sweeps alone (before the superpixel cut).
        labels: [H, W] uint8 Orientation after the superpixel cut.
        support: [H, W] float32 in [0, 1]: in each superpixel that took an orientation, the
            share of its pixels whose sweep label agrees with it; `swept_support` on pixels
            labelled by their sweep alone; 0 where unknown.
    """

    swept: np.ndarray
    labels: np.ndarray
    support: np.ndarray


def _dehomogenise(p: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return p[..., :2] / p[..., 2:3]


def _slide_direction(point: np.ndarray, vp: np.ndarray) -> tuple[np.ndarray, float]:
    """Unit image direction from `point` [2] toward the vanishing point `vp` [3] (homogeneous),
    and the distance to it (inf for a point at infinity)."""
    if abs(vp[2]) > 1e-9 * np.linalg.norm(vp[:2]) + 1e-12:
        delta = vp[:2] / vp[2] - point
        dist = float(np.linalg.norm(delta))
        return delta / max(dist, 1e-12), dist
    return vp[:2] / max(np.linalg.norm(vp[:2]), 1e-12), np.inf


def sweep_polygon(
    segment: np.ndarray,
    vp_own: np.ndarray,
    vp_toward: np.ndarray,
    sign: float,
    blocked: np.ndarray,
    *,
    step: float,
    max_length: float,
    sample_spacing: float,
) -> np.ndarray | None:
    """The image quadrilateral a segment covers when swept along a vanishing direction.

    Args:
        segment: [2, 2] pixel ends of a segment pointing at `vp_own` [3] (homogeneous).
        vp_toward: [3] the vanishing point the ends slide along; sign: +1 toward it, -1 away.
        blocked: [H, W] bool, pixels of the segments that stop the sweep.
        step: pixels per step of the first end; max_length: pixels it may travel at most.
        sample_spacing: pixels between the leading edge's samples of `blocked` (at most the
            width `blocked` lines are drawn with, so that none slips through).
    Returns:
        [4, 2] float corners (start edge, then the last unblocked edge), or None when the
        first step is already blocked or degenerate.
    """
    h, w = blocked.shape
    p1, p2 = segment
    direction, dist = _slide_direction(p1, vp_toward)
    direction = sign * direction
    reach = max_length if sign < 0 else min(max_length, 0.9 * dist)
    steps = int(reach // step)
    if steps < 1:
        return None
    t = step * np.arange(1, steps + 1)
    lead1 = p1[None] + t[:, None] * direction[None]
    lead1_h = np.concatenate([lead1, np.ones((steps, 1))], axis=1)
    own_lines = np.cross(lead1_h, vp_own[None])
    rail2 = np.cross(np.array([p2[0], p2[1], 1.0]), vp_toward)
    lead2 = _dehomogenise(np.cross(own_lines, rail2[None]))
    span = float(np.linalg.norm(p2 - p1))
    ok = np.isfinite(lead2).all(axis=1) & (np.linalg.norm(lead2 - lead1, axis=1) < 4.0 * span + 4.0 * step)
    samples = max(2, int(span // sample_spacing) + 1)
    s = np.linspace(0.0, 1.0, samples)
    pts = lead1[:, None] * (1 - s[None, :, None]) + np.where(ok[:, None], lead2, lead1)[:, None] * s[None, :, None]
    xi, yi = np.rint(pts[..., 0]), np.rint(pts[..., 1])
    inside = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
    hit = np.zeros(inside.shape, dtype=bool)
    hit[inside] = blocked[yi[inside].astype(int), xi[inside].astype(int)]
    stop = ~ok | hit.any(axis=1) | ~inside.any(axis=1)
    last = int(np.argmax(stop)) - 1 if stop.any() else steps - 1
    if last < 0:
        return None
    return np.array([p1, p2, lead2[last], lead1[last]])


def sweep_masks(
    segments: Segments,
    classes: np.ndarray,
    vps: np.ndarray,
    height: int,
    width: int,
    *,
    step: float,
    max_length: float,
    block_width: int,
) -> np.ndarray:
    """[3, 3, H, W] bool: [i, j] is where class-i segments reach when swept along axis j.

    Args:
        segments: the view's segments; classes: [N] their axis (0, 1, 2; -1 none).
        vps: [3, 3] homogeneous vanishing points of the axes (rows).
        step, max_length: as in `sweep_polygon`; block_width: pixels the blocking segments
            are drawn with.
    """
    import cv2

    shift = 4
    out = np.zeros((3, 3, height, width), dtype=np.uint8)
    drawn = np.zeros((3, height, width), dtype=np.uint8)
    for k in range(3):
        for a, b in segments.endpoints[classes == k]:
            cv2.line(drawn[k], tuple(np.rint(a).astype(int)), tuple(np.rint(b).astype(int)), 1, block_width)
    for i in range(3):
        own = segments.endpoints[classes == i]
        for j in range(3):
            if j == i:
                continue
            blocked = drawn[3 - i - j].astype(bool)
            for seg in own:
                for sign in (1.0, -1.0):
                    quad = sweep_polygon(
                        seg, vps[i], vps[j], sign, blocked, step=step, max_length=max_length, sample_spacing=block_width
                    )
                    if quad is None:
                        continue
                    corners = np.rint(np.clip(quad, -4 * width, 4 * width) * (1 << shift)).astype(np.int32)
                    cv2.fillConvexPoly(out[i, j], corners, 1, lineType=cv2.LINE_8, shift=shift)
    return out.astype(bool)


def orientation_from_sweeps(sweeps: np.ndarray, looks_down: np.ndarray) -> np.ndarray:
    """[H, W] uint8 Orientation from `sweep_masks` [3, 3, H, W]; `looks_down` [H, W] bool is
    where the pixel's ray points below the horizon (horizontal surfaces there are floor)."""
    normal_k = np.stack([sweeps[1, 2] & sweeps[2, 1], sweeps[0, 2] & sweeps[2, 0], sweeps[0, 1] & sweeps[1, 0]])
    single = normal_k.sum(axis=0) == 1
    out = np.full(looks_down.shape, Orientation.UNKNOWN, dtype=np.uint8)
    out[single & normal_k[0]] = Orientation.WALL_X
    out[single & normal_k[1]] = Orientation.WALL_Y
    horizontal = single & normal_k[2]
    out[horizontal & looks_down] = Orientation.FLOOR
    out[horizontal & ~looks_down] = Orientation.CEILING
    return out


def close_gaps(swept: np.ndarray, width: int) -> np.ndarray:
    """`swept` [H, W] uint8 Orientation with the unknown gaps narrower than `width` pixels
    between pixels of one orientation given that orientation.

    LSD splits a dark line where another crosses it, so the pixels of a grid line (a tiled
    floor, panelling) are swept by one axis' segments only; without this a tiled wall falls
    apart into cells.
    """
    import cv2

    if width < 2:
        return swept
    kernel = np.ones((width, width), np.uint8)
    unknown = swept == Orientation.UNKNOWN
    claims = np.zeros(swept.shape, dtype=np.int64)
    winner = np.zeros_like(swept)
    for label in list(Orientation)[1:]:
        closed = cv2.morphologyEx((swept == label).astype(np.uint8), cv2.MORPH_CLOSE, kernel).astype(bool)
        claim = unknown & closed
        claims += claim
        winner[claim] = label
    out = swept.copy()
    take = unknown & (claims == 1)
    out[take] = winner[take]
    return out


def cut_by_regions(
    swept: np.ndarray, regions: np.ndarray, looks_down: np.ndarray, *, min_labelled: float, min_majority: float
) -> tuple[np.ndarray, np.ndarray]:
    """Each region takes its majority orientation.

    Args:
        swept: [H, W] uint8 Orientation per pixel; regions: [H, W] int superpixel ids (>= 0).
        looks_down: [H, W] bool; a horizontal region is split at the horizon into floor and
            ceiling pixels.
        min_labelled: a region needs at least this share of labelled pixels ...
        min_majority: ... of which at least this share agree (floor and ceiling count as one).
    Returns:
        labels [H, W] uint8 Orientation and support [H, W] float32 (see OrientationMap).
    """
    classes = np.where(swept == Orientation.CEILING, Orientation.FLOOR, swept).astype(np.int64)
    n = int(regions.max()) + 1 if regions.size else 0
    counts = np.zeros((n, len(Orientation)), dtype=np.int64)
    np.add.at(counts, (regions.ravel(), classes.ravel()), 1)
    size = counts.sum(axis=1)
    labelled = counts[:, 1:].sum(axis=1)
    best = 1 + np.argmax(counts[:, 1:], axis=1)
    agree = counts[np.arange(n), best]
    ok = (labelled >= min_labelled * np.maximum(size, 1)) & (agree >= min_majority * np.maximum(labelled, 1))
    region_label = np.where(ok, best, Orientation.UNKNOWN)
    region_support = np.where(ok, agree / np.maximum(size, 1), 0.0)
    labels = region_label[regions].astype(np.uint8)
    labels[(labels == Orientation.FLOOR) & ~looks_down] = Orientation.CEILING
    return labels, region_support[regions].astype(np.float32)


def orientation_map(
    segments: Segments,
    classes: np.ndarray,
    vps: np.ndarray,
    regions: np.ndarray,
    looks_down: np.ndarray,
    *,
    step: float,
    max_length: float,
    block_width: int,
    min_labelled: float,
    min_majority: float,
    swept_support: float,
    gap_width: int,
) -> OrientationMap:
    """Sweeps, then the superpixel cut (see the module docstring and the two steps' docs).

    Unknown gaps narrower than `gap_width` pixels are closed first (`close_gaps`). Pixels of
    superpixels that took no orientation keep their sweep label, with support
    `swept_support`: superpixels split at every dark line of a tiled floor or a panelled
    wall, and such slivers are mostly unswept line pixels.
    """
    h, w = regions.shape
    sweeps = sweep_masks(segments, classes, vps, h, w, step=step, max_length=max_length, block_width=block_width)
    swept = close_gaps(orientation_from_sweeps(sweeps, looks_down), gap_width)
    labels, support = cut_by_regions(swept, regions, looks_down, min_labelled=min_labelled, min_majority=min_majority)
    undecided = (labels == Orientation.UNKNOWN) & (swept != Orientation.UNKNOWN)
    labels[undecided] = swept[undecided]
    support[undecided] = swept_support
    return OrientationMap(swept=swept, labels=labels, support=support)
