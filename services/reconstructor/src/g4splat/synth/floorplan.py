"""2D floor-plan geometry: rectangles, walls, and where a handheld camera may walk."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import ndimage


@dataclass(frozen=True)
class Rect:
    """An axis-aligned rectangle on the floor, [x0, x1] x [y0, y1] (metres)."""

    x0: float
    y0: float
    x1: float
    y1: float

    @staticmethod
    def around(points: np.ndarray) -> Rect:
        """The bounding rectangle of [N, 2+] points (only x, y are used)."""
        p = np.asarray(points, dtype=np.float64)
        return Rect(
            float(p[:, 0].min()), float(p[:, 1].min()), float(p[:, 0].max()), float(p[:, 1].max())
        )

    @property
    def area(self) -> float:
        return max(self.x1 - self.x0, 0.0) * max(self.y1 - self.y0, 0.0)

    def inflated(self, margin: float) -> Rect:
        return Rect(self.x0 - margin, self.y0 - margin, self.x1 + margin, self.y1 + margin)

    def overlaps(self, other: Rect) -> bool:
        return (
            self.x0 < other.x1 and other.x0 < self.x1 and self.y0 < other.y1 and other.y0 < self.y1
        )

    def contains(self, other: Rect, tolerance: float = 1e-6) -> bool:
        return (
            other.x0 >= self.x0 - tolerance
            and other.y0 >= self.y0 - tolerance
            and other.x1 <= self.x1 + tolerance
            and other.y1 <= self.y1 + tolerance
        )


@dataclass(frozen=True)
class Wall:
    """A straight wall seen from inside: the room lies on its left.

    Attributes:
        origin: [2] start point on the floor; direction: [2] unit vector along the wall;
        length: metres; uv_start: where the wall's pattern coordinate starts, so a pattern
        runs on around corners.
    """

    origin: tuple[float, float]
    direction: tuple[float, float]
    length: float
    uv_start: float = 0.0

    def point(self, s: float) -> np.ndarray:
        """[2] the floor point `s` metres along the wall."""
        return np.asarray(self.origin) + s * np.asarray(self.direction)

    @property
    def inward(self) -> np.ndarray:
        """[2] unit normal pointing into the room."""
        dx, dy = self.direction
        return np.array([-dy, dx])

    def frame(self, s: float, offset: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Rotation [3, 3] and translation [3] of a frame standing on the wall at `s`.

        Its x runs along the wall, y points into the room, z up; `offset` moves it into
        the room. Furniture built with its back on local y = 0 is placed by this frame.
        """
        rotation = np.zeros((3, 3))
        rotation[:2, 0] = self.direction
        rotation[:2, 1] = self.inward
        rotation[2, 2] = 1.0
        p = self.point(s) + offset * self.inward
        return rotation, np.array([p[0], p[1], 0.0])


@dataclass(frozen=True)
class WalkableMap:
    """Where the camera may stand, on a regular grid over the floor.

    Attributes:
        mask: [ny, nx] bool, True where the camera may be (largest connected region only).
        clearance: [ny, nx] metres from each cell to the nearest forbidden cell.
        origin: (x, y) of cell [0, 0]'s centre; cell: cell size (metres).
    """

    mask: np.ndarray
    clearance: np.ndarray
    origin: tuple[float, float]
    cell: float

    @property
    def area(self) -> float:
        return float(self.mask.sum()) * self.cell**2

    def _index(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        xy = np.atleast_2d(xy)
        ix = np.round((xy[:, 0] - self.origin[0]) / self.cell).astype(np.int64)
        iy = np.round((xy[:, 1] - self.origin[1]) / self.cell).astype(np.int64)
        inside = (ix >= 0) & (iy >= 0) & (ix < self.mask.shape[1]) & (iy < self.mask.shape[0])
        return (
            np.clip(ix, 0, self.mask.shape[1] - 1),
            np.clip(iy, 0, self.mask.shape[0] - 1),
            inside,
        )

    def walkable(self, xy: np.ndarray) -> np.ndarray:
        """[N] bool for [N, 2] floor points."""
        ix, iy, inside = self._index(xy)
        return inside & self.mask[iy, ix]

    def clearance_at(self, xy: np.ndarray) -> np.ndarray:
        """[N] metres to the nearest forbidden cell (0 outside the walkable region)."""
        ix, iy, inside = self._index(xy)
        return np.where(inside & self.mask[iy, ix], self.clearance[iy, ix], 0.0)

    def cells(self) -> np.ndarray:
        """[K, 2] centres of the walkable cells."""
        iy, ix = np.nonzero(self.mask)
        return np.column_stack([self.origin[0] + ix * self.cell, self.origin[1] + iy * self.cell])


def walkable_map(
    room: Rect,
    obstacles: Sequence[Rect],
    wall_margin: float,
    obstacle_margin: float,
    cell: float = 0.05,
) -> WalkableMap:
    """The floor of `room` at least `wall_margin` from its walls and `obstacle_margin` from
    every obstacle footprint, reduced to its largest connected region."""
    nx = int(np.ceil((room.x1 - room.x0) / cell))
    ny = int(np.ceil((room.y1 - room.y0) / cell))
    xs = room.x0 + (np.arange(nx) + 0.5) * cell
    ys = room.y0 + (np.arange(ny) + 0.5) * cell
    X, Y = np.meshgrid(xs, ys)
    inner = room.inflated(-wall_margin)
    free = (inner.x0 <= X) & (inner.x1 >= X) & (inner.y0 <= Y) & (inner.y1 >= Y)
    for rect in obstacles:
        r = rect.inflated(obstacle_margin)
        free &= ~((r.x0 <= X) & (r.x1 >= X) & (r.y0 <= Y) & (r.y1 >= Y))
    labels, count = ndimage.label(free)
    if count > 1:
        sizes = ndimage.sum(free, labels, index=np.arange(1, count + 1))
        free = labels == (1 + int(np.argmax(sizes)))
    clearance = ndimage.distance_transform_edt(free) * cell
    return WalkableMap(
        mask=free, clearance=clearance, origin=(float(xs[0]), float(ys[0])), cell=cell
    )
