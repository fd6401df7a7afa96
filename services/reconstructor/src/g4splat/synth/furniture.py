"""Furniture built from boxes, cylinders and ellipsoids.

Every builder returns a `Piece` in its own frame: x across its width centred on 0, y from its
back (y = 0, the side that goes against a wall) to its front, z up from the floor.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from g4splat.synth.geometry import (
    MeshPart,
    box_between,
    concatenate,
    cylinder,
    ellipsoid,
    rotation_z,
    sphere,
)
from g4splat.synth.palette import Palette


class Placement(str, Enum):
    """Where a piece goes: back against a wall, or anywhere on the open floor."""

    WALL = "wall"
    FREE = "free"


@dataclass(frozen=True)
class Piece:
    """One piece of furniture in its own frame (see the module docstring).

    Attributes:
        name: what it is ("sofa", "plant", ...).
        mesh: its surfaces.
        width, depth, height: extents along local x, y, z (metres).
        placement: how the layout places it.
        obstacle: False for what the camera may pass over (a rug).
    """

    name: str
    mesh: MeshPart
    width: float
    depth: float
    height: float
    placement: Placement
    obstacle: bool = True


def _piece(name: str, parts: list[MeshPart], placement: Placement, obstacle: bool = True) -> Piece:
    mesh = concatenate(parts)
    low, high = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    width = float(2 * max(abs(low[0]), abs(high[0])))
    return Piece(name, mesh, width, float(high[1]), float(high[2]), placement, obstacle)


def _offset(rng: np.random.Generator) -> tuple[float, float]:
    u, v = rng.uniform(0.0, 20.0, 2)
    return float(u), float(v)


def _legs(
    x: float, y0: float, y1: float, top: float, size: float, material: int, round_: bool
) -> list[MeshPart]:
    """Four legs at (+-x, y0) and (+-x, y1), from the floor to `top`."""
    legs = []
    for px in (-x, x):
        for py in (y0, y1):
            if round_:
                legs.append(cylinder(size / 2, top, [px, py, 0.0], material, segments=10))
            else:
                h = size / 2
                legs.append(box_between([px - h, py - h, 0.0], [px + h, py + h, top], material))
    return legs


def _handle(x: float, y: float, z: float, material: int) -> MeshPart:
    return box_between([x - 0.05, y, z - 0.008], [x + 0.05, y + 0.02, z + 0.008], material)


def table_lamp(base: np.ndarray, palette: Palette, rng: np.random.Generator) -> MeshPart:
    """A small lamp standing at `base` [3]: round foot, stem, conical shade."""
    foot = palette.ceramic()
    shade = palette.fabric()
    b = np.asarray(base, dtype=np.float64)
    stem = float(rng.uniform(0.18, 0.28))
    return concatenate(
        [
            ellipsoid((0.07, 0.07, 0.06), b + [0, 0, 0.06], foot, 14, 8),
            cylinder(0.01, stem, b + [0, 0, 0.1], foot, segments=8),
            cylinder(
                0.14, 0.18, b + [0, 0, 0.06 + stem], shade, segments=20, caps=False, top_radius=0.09
            ),
        ]
    )


def _book_row(
    x0: float,
    x1: float,
    y: float,
    z: float,
    max_height: float,
    palette: Palette,
    rng: np.random.Generator,
) -> list[MeshPart]:
    """Books standing on a shelf from x0 to x1 with their spines at y, bottoms at z."""
    parts: list[MeshPart] = []
    x = x0 + rng.uniform(0.0, 0.05)
    while x < x1 - 0.02:
        if rng.random() < 0.1:
            gap = rng.uniform(0.08, 0.18)
            if rng.random() < 0.5 and x + gap < x1:
                vase = palette.ceramic()
                r = min(gap / 2 - 0.01, 0.06)
                parts.append(
                    cylinder(
                        r, rng.uniform(0.1, max_height * 0.9), [x + gap / 2, y - 0.12, z], vase, 14
                    )
                )
            x += gap
            continue
        thickness = rng.uniform(0.018, 0.05)
        if x + thickness > x1:
            break
        height = min(rng.uniform(0.16, 0.3), max_height)
        depth = rng.uniform(0.14, 0.22)
        material = palette.book(height)
        parts.append(box_between([x, y - depth, z], [x + thickness, y, z + height], material))
        x += thickness + rng.uniform(0.0, 0.004)
    return parts


def sofa(palette: Palette, rng: np.random.Generator, seats: int | None = None) -> Piece:
    """A sofa (or, with one seat, an armchair): base, back, arms, cushions and pillows."""
    seats = int(rng.integers(2, 4)) if seats is None else seats
    seat_w = rng.uniform(0.55, 0.68)
    arm = rng.uniform(0.13, 0.2)
    w = seats * seat_w + 2 * arm
    d = rng.uniform(0.82, 0.95)
    back_h = rng.uniform(0.75, 0.9)
    arm_h = rng.uniform(0.55, 0.65)
    cover = palette.fabric()
    cushion = cover if rng.random() < 0.5 else palette.fabric()
    legs = palette.wood(dark=True)
    half = w / 2
    parts = _legs(half - 0.06, 0.06, d - 0.06, 0.08, 0.05, legs, round_=True)
    parts += [
        box_between([-half, 0.0, 0.08], [half, d, 0.3], cover, _offset(rng)),
        box_between([-half, 0.0, 0.3], [half, 0.2, back_h], cover, _offset(rng)),
        box_between([-half, 0.0, 0.3], [-half + arm, d, arm_h], cover, _offset(rng)),
        box_between([half - arm, 0.0, 0.3], [half, d, arm_h], cover, _offset(rng)),
    ]
    for i in range(seats):
        x0 = -half + arm + i * seat_w + 0.005
        parts.append(
            box_between([x0, 0.2, 0.3], [x0 + seat_w - 0.01, d - 0.02, 0.43], cushion, _offset(rng))
        )
    pillow = palette.fabric()
    for i in range(seats):
        if seats > 1 and rng.random() < 0.35:
            continue
        cx = -half + arm + (i + 0.5) * seat_w
        parts.append(ellipsoid((seat_w * 0.32, 0.07, 0.17), [cx, 0.29, 0.6], pillow, 16, 10))
    return _piece("sofa" if seats > 1 else "armchair", parts, Placement.WALL)


def armchair(palette: Palette, rng: np.random.Generator) -> Piece:
    piece = sofa(palette, rng, seats=1)
    return Piece("armchair", piece.mesh, piece.width, piece.depth, piece.height, Placement.FREE)


def coffee_table(palette: Palette, rng: np.random.Generator) -> Piece:
    w, d, h = rng.uniform(0.9, 1.2), rng.uniform(0.5, 0.65), rng.uniform(0.38, 0.46)
    wood = palette.wood()
    parts = _legs(w / 2 - 0.04, 0.04, d - 0.04, h, 0.045, wood, round_=bool(rng.random() < 0.5))
    parts.append(box_between([-w / 2, 0, h - 0.04], [w / 2, d, h], wood, _offset(rng)))
    parts.append(
        box_between([-w / 2 + 0.03, 0.03, 0.12], [w / 2 - 0.03, d - 0.03, 0.14], wood, _offset(rng))
    )
    parts.append(
        ellipsoid((0.13, 0.13, 0.05), [w * 0.2, d / 2, h + 0.04], palette.ceramic(), 18, 8)
    )
    z = h
    for _ in range(int(rng.integers(1, 4))):
        bw, bd, bt = rng.uniform(0.18, 0.28), rng.uniform(0.13, 0.2), rng.uniform(0.02, 0.04)
        cx, cy = -w * 0.2 + rng.uniform(-0.02, 0.02), d / 2 + rng.uniform(-0.02, 0.02)
        parts.append(
            box_between(
                [cx - bw / 2, cy - bd / 2, z], [cx + bw / 2, cy + bd / 2, z + bt], palette.book(bw)
            )
        )
        z += bt
    return _piece("coffee_table", parts, Placement.FREE)


def side_table(palette: Palette, rng: np.random.Generator) -> Piece:
    r, h = rng.uniform(0.2, 0.28), rng.uniform(0.5, 0.6)
    wood = palette.wood()
    metal = palette.metal()
    parts = [
        cylinder(r * 0.7, 0.02, [0, r, 0], metal, 18),
        cylinder(0.025, h - 0.03, [0, r, 0.02], metal, 10),
        cylinder(r, 0.03, [0, r, h - 0.03], wood, 24),
    ]
    if rng.random() < 0.7:
        parts.append(table_lamp(np.array([0.0, r, h]), palette, rng))
    return _piece("side_table", parts, Placement.WALL)


def tv_stand(palette: Palette, rng: np.random.Generator) -> Piece:
    w, d, h = rng.uniform(1.3, 1.8), 0.42, rng.uniform(0.45, 0.55)
    wood = palette.wood()
    metal = palette.metal()
    parts = [box_between([-w / 2, 0, 0.05], [w / 2, d, h], wood, _offset(rng))]
    parts += _legs(w / 2 - 0.05, 0.05, d - 0.05, 0.05, 0.04, metal, round_=True)
    doors = 3 if w > 1.5 else 2
    door_w = (w - 0.04) / doors
    for i in range(doors):
        x0 = -w / 2 + 0.02 + i * door_w
        parts.append(
            box_between(
                [x0 + 0.005, d, 0.08],
                [x0 + door_w - 0.005, d + 0.015, h - 0.03],
                wood,
                _offset(rng),
            )
        )
        parts.append(_handle(x0 + door_w / 2, d + 0.015, h - 0.09, metal))
    tv_w = min(w - 0.2, rng.uniform(1.0, 1.3))
    tv_h = tv_w * 9 / 16
    bottom = h + 0.08
    bezel = palette.metal()
    parts += [
        box_between([-0.15, 0.08, h], [0.15, 0.3, h + 0.02], bezel),
        box_between([-0.03, 0.14, h + 0.02], [0.03, 0.17, bottom + 0.1], bezel),
        box_between([-tv_w / 2, 0.1, bottom], [tv_w / 2, 0.14, bottom + tv_h], bezel),
        box_between(
            [-tv_w / 2 + 0.02, 0.14, bottom + 0.02],
            [tv_w / 2 - 0.02, 0.145, bottom + tv_h - 0.02],
            palette.artwork(dim=0.6),
        ),
    ]
    return _piece("tv_stand", parts, Placement.WALL)


def bookshelf(palette: Palette, rng: np.random.Generator) -> Piece:
    w, d, h = rng.uniform(0.8, 1.2), 0.32, rng.uniform(1.7, 2.0)
    wood = palette.wood()
    back = palette.plaster() if rng.random() < 0.5 else palette.wood()
    t = 0.02
    parts = [
        box_between([-w / 2, 0, 0], [-w / 2 + t, d, h], wood, _offset(rng)),
        box_between([w / 2 - t, 0, 0], [w / 2, d, h], wood, _offset(rng)),
        box_between([-w / 2, 0, h - t], [w / 2, d, h], wood, _offset(rng)),
        box_between([-w / 2 + t, 0.0, 0.0], [w / 2 - t, 0.01, h - t], back),
    ]
    shelves = int(round(h / 0.37))
    spacing = (h - 0.08 - t) / shelves
    for i in range(shelves):
        z = 0.08 + i * spacing
        parts.append(box_between([-w / 2 + t, 0.01, z - t], [w / 2 - t, d, z], wood, _offset(rng)))
        parts += _book_row(-w / 2 + t, w / 2 - t, d - 0.03, z, spacing - 0.04, palette, rng)
    return _piece("bookshelf", parts, Placement.WALL)


def floor_lamp(palette: Palette, rng: np.random.Generator) -> Piece:
    metal = palette.metal()
    shade = palette.fabric() if rng.random() < 0.5 else palette.ceramic()
    pole = rng.uniform(1.35, 1.6)
    parts = [
        cylinder(0.16, 0.03, [0, 0.22, 0], metal, 20),
        cylinder(0.013, pole, [0, 0.22, 0.03], metal, 10),
        cylinder(0.22, 0.32, [0, 0.22, pole - 0.1], shade, 24, caps=False, top_radius=0.15),
    ]
    return _piece("floor_lamp", parts, Placement.WALL)


def plant(palette: Palette, rng: np.random.Generator) -> Piece:
    """A potted plant: a cluster of ellipsoid leaves around a stem, the non-planar piece."""
    pot = palette.ceramic()
    leaves = [palette.foliage(), palette.foliage()]
    r_pot = rng.uniform(0.12, 0.18)
    h_pot = rng.uniform(0.25, 0.4)
    crown = rng.uniform(0.25, 0.42)
    centre_z = h_pot + rng.uniform(0.35, 0.9)
    cy = crown
    parts = [
        cylinder(r_pot, h_pot, [0, cy, 0], pot, 20, top_radius=r_pot * 1.25),
        cylinder(0.015, centre_z - h_pot, [0, cy, h_pot], leaves[0], 8),
    ]
    for _ in range(int(rng.integers(16, 30))):
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        offset = direction * crown * rng.uniform(0.3, 0.9) * np.array([1.0, 1.0, 1.3])
        radius = rng.uniform(0.05, 0.12)
        centre = np.array([0.0, cy, centre_z]) + offset
        centre[2] = max(centre[2], h_pot + radius * 0.6)
        squash = rng.uniform(0.5, 1.0)
        parts.append(
            ellipsoid(
                (radius, radius * rng.uniform(0.7, 1.0), radius * squash),
                centre,
                leaves[int(rng.integers(2))],
                12,
                8,
            )
        )
    return _piece("plant", parts, Placement.WALL)


def chair(palette: Palette, rng: np.random.Generator, wood: int | None = None) -> Piece:
    """A dining chair; the sitter faces +y, the backrest is at y = 0."""
    wood = palette.wood() if wood is None else wood
    seat = rng.uniform(0.42, 0.48)
    s, top = 0.44, rng.uniform(0.85, 0.95)
    parts = _legs(s / 2 - 0.02, 0.02, s - 0.02, seat - 0.04, 0.035, wood, round_=False)
    parts.append(box_between([-s / 2, 0, seat - 0.04], [s / 2, s, seat], wood, _offset(rng)))
    if rng.random() < 0.6:
        parts.append(
            box_between(
                [-s / 2 + 0.02, 0.04, seat], [s / 2 - 0.02, s - 0.02, seat + 0.03], palette.fabric()
            )
        )
    for px in (-s / 2 + 0.02, s / 2 - 0.02):
        parts.append(box_between([px - 0.0175, 0.0025, seat], [px + 0.0175, 0.0375, top], wood))
    for z in (top - 0.08, seat + 0.22):
        parts.append(
            box_between([-s / 2 + 0.035, 0.005, z - 0.03], [s / 2 - 0.035, 0.035, z + 0.03], wood)
        )
    return _piece("chair", parts, Placement.FREE)


def table(palette: Palette, rng: np.random.Generator, wood: int | None = None) -> Piece:
    wood = palette.wood() if wood is None else wood
    w, d, h = rng.uniform(1.1, 1.5), rng.uniform(0.75, 0.9), rng.uniform(0.73, 0.77)
    parts = _legs(
        w / 2 - 0.06, 0.06, d - 0.06, h - 0.04, 0.06, wood, round_=bool(rng.random() < 0.4)
    )
    parts.append(box_between([-w / 2, 0, h - 0.04], [w / 2, d, h], wood, _offset(rng)))
    parts.append(
        cylinder(
            0.08, 0.2, [rng.uniform(-0.2, 0.2), d / 2, h], palette.ceramic(), 16, top_radius=0.05
        )
    )
    return _piece("table", parts, Placement.FREE)


def desk(palette: Palette, rng: np.random.Generator) -> Piece:
    w, d, h = rng.uniform(1.2, 1.6), rng.uniform(0.65, 0.75), 0.74
    top = palette.wood() if rng.random() < 0.6 else palette.plaster()
    metal = palette.metal()
    parts = [box_between([-w / 2, 0, h - 0.03], [w / 2, d, h], top, _offset(rng))]
    parts += _legs(w / 2 - 0.04, 0.04, d - 0.04, h - 0.03, 0.05, metal, round_=False)
    side = 1.0 if rng.random() < 0.5 else -1.0
    px = side * (w / 2 - 0.25)
    parts.append(box_between([px - 0.2, 0.05, 0.05], [px + 0.2, d - 0.05, h - 0.08], metal))
    for i in range(3):
        z0 = 0.07 + i * 0.2
        parts.append(
            box_between(
                [px - 0.19, d - 0.05, z0], [px + 0.19, d - 0.035, z0 + 0.18], palette.metal()
            )
        )
        parts.append(_handle(px, d - 0.035, z0 + 0.14, metal))
    mx = -side * rng.uniform(0.0, 0.2)
    screen_w = rng.uniform(0.5, 0.65)
    screen_h = screen_w * 0.6
    frame = palette.metal()
    parts += [
        box_between([mx - 0.12, 0.12, h], [mx + 0.12, 0.3, h + 0.015], frame),
        box_between([mx - 0.025, 0.15, h], [mx + 0.025, 0.18, h + 0.2], frame),
        box_between(
            [mx - screen_w / 2, 0.16, h + 0.12],
            [mx + screen_w / 2, 0.2, h + 0.12 + screen_h],
            frame,
        ),
        box_between(
            [mx - screen_w / 2 + 0.015, 0.2, h + 0.135],
            [mx + screen_w / 2 - 0.015, 0.203, h + 0.105 + screen_h],
            palette.artwork(dim=0.7),
        ),
        box_between([mx - 0.22, 0.38, h], [mx + 0.22, 0.53, h + 0.02], palette.metal()),
    ]
    parts.append(cylinder(0.04, 0.1, [mx + 0.35 * side * -1, 0.45, h], palette.ceramic(), 16))
    parts.append(
        box_between(
            [mx + side * 0.3 - 0.1, 0.3, h],
            [mx + side * 0.3 + 0.11, 0.6, h + 0.01],
            palette.plaster(),
        )
    )
    return _piece("desk", parts, Placement.WALL)


def office_chair(palette: Palette, rng: np.random.Generator) -> Piece:
    metal = palette.metal()
    cover = palette.fabric()
    cy = 0.32
    parts = [
        cylinder(0.04, 0.06, [0, cy, 0.04], metal, 12),
        cylinder(0.022, 0.36, [0, cy, 0.08], metal, 10),
    ]
    for k in range(5):
        spoke = box_between([0.0, -0.02, 0.05], [0.3, 0.02, 0.08], metal)
        rotation = rotation_z(2 * np.pi * k / 5 + 0.3)
        parts.append(spoke.transformed(rotation, [0.0, cy, 0.0]))
        end = rotation @ np.array([0.28, 0.0, 0.0])
        parts.append(sphere(0.03, [end[0], cy + end[1], 0.03], metal, 8))
    seat_z = rng.uniform(0.44, 0.5)
    parts += [
        box_between(
            [-0.25, cy - 0.24, seat_z - 0.08], [0.25, cy + 0.24, seat_z], cover, _offset(rng)
        ),
        box_between([-0.03, 0.04, seat_z - 0.06], [0.03, 0.08, seat_z + 0.2], metal),
        box_between([-0.23, 0.0, seat_z + 0.15], [0.23, 0.07, seat_z + 0.6], cover, _offset(rng)),
    ]
    for px in (-0.27, 0.23):
        parts.append(
            box_between(
                [px, cy - 0.15, seat_z + 0.18], [px + 0.04, cy + 0.15, seat_z + 0.21], metal
            )
        )
        parts.append(
            box_between(
                [px + 0.01, cy - 0.02, seat_z - 0.02], [px + 0.03, cy + 0.0, seat_z + 0.18], metal
            )
        )
    return _piece("office_chair", parts, Placement.FREE)


def filing_cabinet(palette: Palette, rng: np.random.Generator) -> Piece:
    metal = palette.metal()
    front = palette.metal()
    w, d, h = 0.45, 0.6, rng.uniform(0.7, 1.3)
    drawers = max(2, int(round(h / 0.33)))
    parts = [box_between([-w / 2, 0, 0], [w / 2, d, h], metal)]
    step = (h - 0.04) / drawers
    for i in range(drawers):
        z0 = 0.02 + i * step
        parts.append(
            box_between(
                [-w / 2 + 0.01, d, z0 + 0.005], [w / 2 - 0.01, d + 0.015, z0 + step - 0.005], front
            )
        )
        parts.append(_handle(0.0, d + 0.015, z0 + step * 0.75, metal))
        parts.append(
            box_between(
                [-0.05, d + 0.015, z0 + step * 0.45],
                [0.05, d + 0.017, z0 + step * 0.55],
                palette.plaster(),
            )
        )
    if rng.random() < 0.6:
        parts.append(cylinder(0.1, 0.25, [0.0, d / 2, h], palette.ceramic(), 16, top_radius=0.12))
    return _piece("filing_cabinet", parts, Placement.WALL)


def bed(palette: Palette, rng: np.random.Generator) -> Piece:
    w, length = rng.uniform(1.4, 1.8), rng.uniform(2.0, 2.1)
    frame = palette.wood()
    sheet = palette.plaster(saturation=0.05)
    duvet = palette.fabric()
    parts = [
        box_between([-w / 2, 0.05, 0.0], [w / 2, length, 0.3], frame, _offset(rng)),
        box_between([-w / 2 + 0.02, 0.07, 0.3], [w / 2 - 0.02, length - 0.02, 0.5], sheet),
        box_between([-w / 2 - 0.02, 0.55, 0.5], [w / 2 + 0.02, length, 0.56], duvet, _offset(rng)),
        box_between([-w / 2 - 0.03, 0.55, 0.28], [-w / 2 - 0.02, length, 0.56], duvet),
        box_between([w / 2 + 0.02, 0.55, 0.28], [w / 2 + 0.03, length, 0.56], duvet),
        box_between([-w / 2 - 0.02, length, 0.28], [w / 2 + 0.02, length + 0.01, 0.56], duvet),
        box_between(
            [-w / 2 - 0.04, 0.0, 0.0],
            [w / 2 + 0.04, 0.06, rng.uniform(0.95, 1.2)],
            palette.wood() if rng.random() < 0.5 else palette.fabric(),
            _offset(rng),
        ),
    ]
    pillow = palette.fabric()
    for px in (-w / 4, w / 4):
        parts.append(ellipsoid((w / 4.6, 0.16, 0.07), [px, 0.3, 0.57], pillow, 16, 10))
    return _piece("bed", parts, Placement.WALL)


def nightstand(palette: Palette, rng: np.random.Generator, wood: int | None = None) -> Piece:
    wood = palette.wood() if wood is None else wood
    metal = palette.metal()
    w, d, h = rng.uniform(0.4, 0.5), 0.4, rng.uniform(0.5, 0.6)
    parts = [box_between([-w / 2, 0, 0.04], [w / 2, d, h], wood, _offset(rng))]
    parts += _legs(w / 2 - 0.03, 0.03, d - 0.03, 0.04, 0.03, metal, round_=True)
    parts.append(
        box_between(
            [-w / 2 + 0.02, d, h - 0.2], [w / 2 - 0.02, d + 0.015, h - 0.03], wood, _offset(rng)
        )
    )
    parts.append(_handle(0.0, d + 0.015, h - 0.115, metal))
    parts.append(table_lamp(np.array([0.0, d / 2, h]), palette, rng))
    return _piece("nightstand", parts, Placement.WALL)


def wardrobe(palette: Palette, rng: np.random.Generator) -> Piece:
    w, d, h = rng.uniform(1.0, 1.6), 0.6, rng.uniform(1.9, 2.2)
    wood = palette.wood()
    metal = palette.metal()
    parts = [box_between([-w / 2, 0, 0.06], [w / 2, d, h], wood, _offset(rng))]
    parts.append(
        box_between(
            [-w / 2 + 0.02, 0.02, 0.0], [w / 2 - 0.02, d - 0.02, 0.06], palette.wood(dark=True)
        )
    )
    doors = 3 if w > 1.3 else 2
    door_w = (w - 0.02) / doors
    for i in range(doors):
        x0 = -w / 2 + 0.01 + i * door_w
        parts.append(
            box_between(
                [x0 + 0.003, d, 0.08], [x0 + door_w - 0.003, d + 0.02, h - 0.02], wood, _offset(rng)
            )
        )
        hx = x0 + (door_w - 0.05 if i % 2 == 0 else 0.05)
        parts.append(
            box_between(
                [hx - 0.01, d + 0.02, h / 2 - 0.15], [hx + 0.01, d + 0.04, h / 2 + 0.15], metal
            )
        )
    return _piece("wardrobe", parts, Placement.WALL)


def dresser(palette: Palette, rng: np.random.Generator) -> Piece:
    w, d, h = rng.uniform(1.0, 1.4), 0.5, rng.uniform(0.8, 0.95)
    wood = palette.wood()
    knob = palette.metal()
    parts = [box_between([-w / 2, 0, 0.05], [w / 2, d, h], wood, _offset(rng))]
    parts += _legs(w / 2 - 0.04, 0.04, d - 0.04, 0.05, 0.04, wood, round_=False)
    rows = 3
    row_h = (h - 0.1) / rows
    for r in range(rows):
        for c in (-1, 1):
            x0 = 0.0 if c > 0 else -w / 2 + 0.02
            x1 = w / 2 - 0.02 if c > 0 else 0.0
            z0 = 0.07 + r * row_h
            parts.append(
                box_between(
                    [x0 + 0.004, d, z0 + 0.004],
                    [x1 - 0.004, d + 0.018, z0 + row_h - 0.004],
                    wood,
                    _offset(rng),
                )
            )
            parts.append(sphere(0.018, [(x0 + x1) / 2, d + 0.03, z0 + row_h / 2], knob, 10))
    parts.append(
        cylinder(
            0.07,
            rng.uniform(0.2, 0.35),
            [w / 2 - 0.2, d / 2, h],
            palette.ceramic(),
            16,
            top_radius=0.05,
        )
    )
    parts.append(
        box_between(
            [-w / 2 + 0.15, 0.05, h], [-w / 2 + 0.4, 0.07, h + 0.3], palette.wood(dark=True)
        )
    )
    parts.append(
        box_between(
            [-w / 2 + 0.17, 0.07, h + 0.02], [-w / 2 + 0.38, 0.075, h + 0.28], palette.artwork()
        )
    )
    return _piece("dresser", parts, Placement.WALL)


def rug(
    palette: Palette,
    rng: np.random.Generator,
    width: float | None = None,
    depth: float | None = None,
) -> Piece:
    w = rng.uniform(1.6, 2.4) if width is None else width
    d = rng.uniform(1.2, 1.8) if depth is None else depth
    parts = [box_between([-w / 2, 0, 0], [w / 2, d, 0.012], palette.rug(), _offset(rng))]
    return _piece("rug", parts, Placement.FREE, obstacle=False)


def ottoman(palette: Palette, rng: np.random.Generator) -> Piece:
    r = rng.uniform(0.22, 0.3)
    parts = [cylinder(r, rng.uniform(0.35, 0.45), [0, r, 0], palette.fabric(), 24)]
    return _piece("ottoman", parts, Placement.FREE)
