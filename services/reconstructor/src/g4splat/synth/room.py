"""The room shell: floor, walls, ceiling, an alcove, a door, skirting and ceiling lamps."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from g4splat.synth.config import SynthConfig
from g4splat.synth.floorplan import Rect, Wall
from g4splat.synth.geometry import MeshPart, box_between, concatenate, cylinder, flipped, quad
from g4splat.synth.palette import Palette

_DOOR_WIDTH = 0.9
_DOOR_HEIGHT = 2.05
_SKIRTING_HEIGHT = 0.08
_SKIRTING_DEPTH = 0.015


@dataclass(frozen=True)
class Opening:
    """A span [s0, s1] of a wall, from the floor up to `height` (metres)."""

    wall: int
    s0: float
    s1: float
    height: float


@dataclass(frozen=True)
class PointLight:
    """A point light; irradiance at distance d is intensity / (1 + (d / falloff)^2)."""

    position: tuple[float, float, float]
    intensity: float
    color: tuple[float, float, float]


@dataclass(frozen=True)
class Room:
    """The empty room.

    Attributes:
        width, depth, height: main room extents along x, y, z (metres); the main room is
            [0, width] x [0, depth] x [0, height].
        walls: the four main walls, counter-clockwise from the one at y = 0.
        alcove: where the alcove opens; alcove_floor: its floor rectangle; alcove_back: its
            back wall (furniture may stand against it).
        door: the closed door's span.
        keep_clear: floor rectangles no furniture may cover (in front of door and alcove).
        lights: the ceiling lights.
        mesh: all surfaces of the shell.
    """

    width: float
    depth: float
    height: float
    walls: tuple[Wall, Wall, Wall, Wall]
    alcove: Opening
    alcove_floor: Rect
    alcove_back: Wall
    door: Opening
    keep_clear: tuple[Rect, ...]
    lights: tuple[PointLight, ...]
    mesh: MeshPart

    @property
    def floor(self) -> Rect:
        return Rect(0.0, 0.0, self.width, self.depth)

    def placement_walls(self) -> tuple[Wall, ...]:
        """Walls furniture may stand against: the four main walls and the alcove's back."""
        return (*self.walls, self.alcove_back)


def _main_walls(width: float, depth: float) -> tuple[Wall, Wall, Wall, Wall]:
    corners = [(0.0, 0.0), (width, 0.0), (width, depth), (0.0, depth)]
    walls = []
    start = 0.0
    for i, (x, y) in enumerate(corners):
        nx, ny = corners[(i + 1) % 4]
        length = float(np.hypot(nx - x, ny - y))
        walls.append(Wall((x, y), ((nx - x) / length, (ny - y) / length), length, start))
        start += length
    return tuple(walls)  # type: ignore[return-value]


def vertical_quad(
    start: np.ndarray, end: np.ndarray, z0: float, z1: float, material: int, u0: float = 0.0
) -> MeshPart:
    """A wall rectangle from floor point `start` [2] to `end` [2], z in [z0, z1], facing left
    of start -> end; surface coordinates (metres along the wall from `u0`, height)."""
    s, e = np.asarray(start, dtype=np.float64), np.asarray(end, dtype=np.float64)
    part = quad(
        [s[0], s[1], z0], [e[0] - s[0], e[1] - s[1], 0.0], [0.0, 0.0, z1 - z0], material, (u0, z0)
    )
    return flipped(part)


def wall_rectangles(
    length: float, height: float, openings: list[tuple[float, float, float]]
) -> list[tuple[float, float, float, float]]:
    """The wall [0, length] x [0, height] minus floor-standing openings (s0, s1, top).

    Returns rectangles (s0, s1, z0, z1) that tile what remains.
    """
    cuts = sorted({0.0, length, *(o[0] for o in openings), *(o[1] for o in openings)})
    rects = []
    for a, b in itertools.pairwise(cuts):
        if b - a < 1e-9:
            continue
        mid = (a + b) / 2
        top = max((o[2] for o in openings if o[0] <= mid <= o[1]), default=0.0)
        if top < height:
            rects.append((a, b, top, height))
    return rects


def _door(wall: Wall, center_s: float, palette: Palette) -> MeshPart:
    rotation, translation = wall.frame(center_s)
    slab = palette.wood(dark=False)
    trim = palette.plaster(saturation=0.02)
    metal = palette.metal()
    half = _DOOR_WIDTH / 2
    frame_w, proud = 0.07, 0.045
    parts = [
        box_between([-half, 0.0, 0.0], [half, 0.035, _DOOR_HEIGHT], slab),
        box_between([-half - frame_w, 0.0, 0.0], [-half, proud, _DOOR_HEIGHT + frame_w], trim),
        box_between([half, 0.0, 0.0], [half + frame_w, proud, _DOOR_HEIGHT + frame_w], trim),
        box_between([-half, 0.0, _DOOR_HEIGHT], [half, proud, _DOOR_HEIGHT + frame_w], trim),
        box_between([half - 0.12, 0.035, 0.98], [half - 0.06, 0.05, 1.14], metal),
        box_between([half - 0.2, 0.05, 1.02], [half - 0.06, 0.075, 1.04], metal),
    ]
    return concatenate(parts).transformed(rotation, translation)


def _lights(
    width: float, depth: float, height: float, rng: np.random.Generator, config: SynthConfig
) -> tuple[PointLight, ...]:
    count = int(rng.integers(config.light_count[0], config.light_count[1] + 1))
    margin = 0.8
    chosen: list[np.ndarray] = []
    for _ in range(200):
        if len(chosen) == count:
            break
        p = rng.uniform([margin, margin], [width - margin, depth - margin])
        if all(np.linalg.norm(p - q) > 1.4 for q in chosen):
            chosen.append(p)
    z = height - 0.25
    positions = np.array([[p[0], p[1], z] for p in chosen])
    floor_points = np.stack(
        np.meshgrid(np.linspace(0.5, width - 0.5, 8), np.linspace(0.5, depth - 0.5, 8)), -1
    ).reshape(-1, 2)
    floor_points = np.column_stack([floor_points, np.full(len(floor_points), 0.5)])
    distance = np.linalg.norm(floor_points[:, None] - positions[None], axis=-1)
    cosine = (z - 0.5) / distance
    per_unit = (cosine / (1 + (distance / config.light_falloff_m) ** 2)).sum(axis=1).mean()
    # Expose like an auto-exposing camera: direct light averages 0.9 on furniture height.
    intensity = 0.9 / per_unit
    lights = []
    for p in positions:
        warmth = rng.uniform(0.0, 0.12)
        lights.append(
            PointLight(
                position=(float(p[0]), float(p[1]), float(p[2])),
                intensity=float(intensity * rng.uniform(0.85, 1.15)),
                color=(1.0, 1.0 - warmth * 0.5, 1.0 - warmth),
            )
        )
    return tuple(lights)


def build_room(rng: np.random.Generator, palette: Palette, config: SynthConfig) -> Room:
    """Draw the room's size, alcove, door and lights, and build its surfaces."""
    width = float(rng.uniform(*config.room_width_m))
    depth = float(rng.uniform(*config.room_depth_m))
    height = float(rng.uniform(*config.room_height_m))
    walls = _main_walls(width, depth)

    alcove_wall = int(rng.integers(4))
    aw = walls[alcove_wall]
    alcove_width = float(min(rng.uniform(*config.alcove_width_m), aw.length - 1.4))
    a0 = float(rng.uniform(0.5, aw.length - 0.5 - alcove_width))
    a1 = a0 + alcove_width
    alcove_depth = float(rng.uniform(*config.alcove_depth_m))
    alcove_height = height if rng.random() < 0.5 else config.doorway_height_m
    alcove = Opening(alcove_wall, a0, a1, alcove_height)

    door_wall = int((alcove_wall + rng.integers(1, 4)) % 4)
    dw = walls[door_wall]
    door_s = float(rng.uniform(0.35 + _DOOR_WIDTH / 2, dw.length - 0.35 - _DOOR_WIDTH / 2))
    door = Opening(door_wall, door_s - _DOOR_WIDTH / 2, door_s + _DOOR_WIDTH / 2, _DOOR_HEIGHT)

    floor_m = palette.floor()
    ceiling_m = palette.plaster(saturation=0.03)
    wall_m = palette.wall()
    accent_wall = int(rng.integers(4)) if rng.random() < 0.6 else -1
    accent_m = palette.wall()
    alcove_m = palette.wall()
    skirting_m = palette.plaster(saturation=0.02)

    parts = [quad([0, 0, 0], [width, 0, 0], [0, depth, 0], floor_m)]
    parts.append(flipped(quad([0, 0, height], [width, 0, 0], [0, depth, 0], ceiling_m)))
    for i, wall in enumerate(walls):
        material = accent_m if i == accent_wall else wall_m
        cut = [(a0, a1, alcove_height)] if i == alcove_wall else []
        for s0, s1, z0, z1 in wall_rectangles(wall.length, height, cut):
            parts.append(
                vertical_quad(wall.point(s0), wall.point(s1), z0, z1, material, wall.uv_start + s0)
            )
        gaps = cut + ([(door.s0, door.s1, _DOOR_HEIGHT)] if i == door_wall else [])
        for s0, s1, z0, _ in wall_rectangles(wall.length, _SKIRTING_HEIGHT, gaps):
            if z0 > 0:
                continue
            rotation, translation = wall.frame(0.0)
            board = box_between([s0, 0.0, 0.0], [s1, _SKIRTING_DEPTH, _SKIRTING_HEIGHT], skirting_m)
            parts.append(board.transformed(rotation, translation))

    out = -aw.inward
    p0, p1 = aw.point(a0), aw.point(a1)
    q0, q1 = p0 + out * alcove_depth, p1 + out * alcove_depth
    parts.append(vertical_quad(p0, q0, 0.0, alcove_height, alcove_m, 0.0))
    parts.append(vertical_quad(q0, q1, 0.0, alcove_height, alcove_m, alcove_depth))
    parts.append(vertical_quad(q1, p1, 0.0, alcove_height, alcove_m, alcove_depth + alcove_width))
    alcove_floor = Rect.around(np.array([p0, p1, q0, q1]))
    fx, fy = alcove_floor.x1 - alcove_floor.x0, alcove_floor.y1 - alcove_floor.y0
    corner = [alcove_floor.x0, alcove_floor.y0]
    parts.append(quad([*corner, 0.0], [fx, 0, 0], [0, fy, 0], floor_m, (corner[0], corner[1])))
    parts.append(flipped(quad([*corner, alcove_height], [fx, 0, 0], [0, fy, 0], ceiling_m)))
    alcove_back = Wall((float(q0[0]), float(q0[1])), aw.direction, alcove_width)

    parts.append(_door(dw, door_s, palette))

    lights = _lights(width, depth, height, rng, config)
    fixture_m = palette.ceramic()
    for light in lights:
        x, y, _ = light.position
        parts.append(cylinder(0.16, 0.07, [x, y, height - 0.07], fixture_m, caps=True))

    keep_clear = (
        _zone_in_front(dw, door.s0 - 0.1, door.s1 + 0.1, 1.0),
        _zone_in_front(aw, a0, a1, 0.7),
    )
    return Room(
        width=width,
        depth=depth,
        height=height,
        walls=walls,
        alcove=alcove,
        alcove_floor=alcove_floor,
        alcove_back=alcove_back,
        door=door,
        keep_clear=keep_clear,
        lights=lights,
        mesh=concatenate(parts),
    )


def _zone_in_front(wall: Wall, s0: float, s1: float, reach: float) -> Rect:
    a, b = wall.point(s0), wall.point(s1)
    return Rect.around(np.array([a, b, a + wall.inward * reach, b + wall.inward * reach]))
