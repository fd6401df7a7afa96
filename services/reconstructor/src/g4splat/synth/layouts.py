"""Furnished rooms: which furniture a kind of room gets, and where it stands."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from g4splat.synth import furniture as fn
from g4splat.synth.config import RoomKind, SynthConfig
from g4splat.synth.floorplan import Rect, Wall, walkable_map
from g4splat.synth.furniture import Piece, Placement
from g4splat.synth.geometry import MeshPart, box_between, concatenate, rotation_z
from g4splat.synth.palette import Palette
from g4splat.synth.room import Room, build_room
from g4splat.synth.textures import Material

_WALL_GAP = 0.02
_MAX_STANDOFF = 0.12
_CLEARANCE = 0.05
_LAYOUT_ATTEMPTS = 20


@dataclass(frozen=True)
class Member:
    """A piece inside a group: rotated by `yaw` (radians), its origin moved to `offset`."""

    piece: Piece
    yaw: float = 0.0
    offset: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class Group:
    """Pieces placed together (a bed and its nightstands), in one frame like a `Piece`'s."""

    members: tuple[Member, ...]
    placement: Placement


@dataclass(frozen=True)
class PlacedPiece:
    """A piece in the world frame. bounds: [2, 3] min and max corners (metres)."""

    name: str
    mesh: MeshPart
    bounds: np.ndarray
    obstacle: bool

    @property
    def footprint(self) -> Rect:
        return Rect(*self.bounds[0, :2], *self.bounds[1, :2])


@dataclass(frozen=True)
class Layout:
    """A furnished room: the shell, the furniture, every surface and the material table."""

    kind: RoomKind
    room: Room
    pieces: tuple[PlacedPiece, ...]
    mesh: MeshPart
    materials: tuple[Material, ...]

    @property
    def obstacles(self) -> list[Rect]:
        return [p.footprint for p in self.pieces if p.obstacle]

    def bounds(self) -> np.ndarray:
        """[2, 3] min and max corners of all surfaces."""
        return np.stack([self.mesh.vertices.min(axis=0), self.mesh.vertices.max(axis=0)])


Recipe = Callable[[Palette, np.random.Generator], Group]


def _single(builder: Callable[[Palette, np.random.Generator], Piece]) -> Recipe:
    def recipe(palette: Palette, rng: np.random.Generator) -> Group:
        piece = builder(palette, rng)
        return Group((Member(piece),), piece.placement)

    return recipe


def _sofa_group(palette: Palette, rng: np.random.Generator) -> Group:
    sofa = fn.sofa(palette, rng)
    table = fn.coffee_table(palette, rng)
    gap = rng.uniform(0.35, 0.5)
    rug = fn.rug(
        palette, rng, width=sofa.width + rng.uniform(-0.2, 0.3), depth=table.depth + 2 * gap + 0.3
    )
    return Group(
        (
            Member(sofa),
            Member(table, offset=(0.0, sofa.depth + gap)),
            Member(rug, offset=(0.0, sofa.depth - 0.1)),
        ),
        Placement.WALL,
    )


def _bed_group(palette: Palette, rng: np.random.Generator) -> Group:
    bed = fn.bed(palette, rng)
    wood = palette.wood()
    members = [Member(bed)]
    for side in (-1.0, 1.0):
        stand = fn.nightstand(palette, rng, wood)
        members.append(Member(stand, offset=(side * (bed.width / 2 + 0.05 + stand.width / 2), 0.0)))
    return Group(tuple(members), Placement.WALL)


def _desk_group(palette: Palette, rng: np.random.Generator) -> Group:
    desk = fn.desk(palette, rng)
    seat = fn.office_chair(palette, rng)
    shift = rng.uniform(-0.15, 0.15)
    return Group(
        (Member(desk), Member(seat, yaw=np.pi, offset=(shift, desk.depth + seat.depth - 0.25))),
        Placement.WALL,
    )


def _table_group(palette: Palette, rng: np.random.Generator) -> Group:
    wood = palette.wood()
    table = fn.table(palette, rng, wood)
    members = [Member(table)]
    per_side = 2 if table.width > 1.25 and rng.random() < 0.6 else 1
    for k in range(per_side):
        x = 0.0 if per_side == 1 else (k - 0.5) * table.width * 0.5
        front = fn.chair(palette, rng, wood)
        members.append(Member(front, offset=(x, -front.depth + 0.12)))
        if rng.random() < 0.8:
            back = fn.chair(palette, rng, wood)
            members.append(Member(back, yaw=np.pi, offset=(x, table.depth + back.depth - 0.12)))
    return Group(tuple(members), Placement.FREE)


@dataclass(frozen=True)
class _Recipes:
    """What a kind of room gets: every anchor, then extras (each at most its limit) until
    the room has its drawn number of pieces."""

    anchors: tuple[Recipe, ...]
    extras: tuple[tuple[Recipe, int], ...]


_KINDS: dict[RoomKind, _Recipes] = {
    RoomKind.LIVING: _Recipes(
        anchors=(
            _sofa_group,
            _single(fn.tv_stand),
            _single(fn.bookshelf),
            _single(fn.plant),
            _single(fn.floor_lamp),
            _single(fn.armchair),
        ),
        extras=(
            (_single(fn.armchair), 2),
            (_single(fn.side_table), 2),
            (_single(fn.plant), 2),
            (_single(fn.bookshelf), 2),
            (_single(fn.dresser), 1),
            (_table_group, 1),
            (_single(fn.ottoman), 1),
            (_single(fn.floor_lamp), 2),
        ),
    ),
    RoomKind.OFFICE: _Recipes(
        anchors=(
            _desk_group,
            _desk_group,
            _single(fn.bookshelf),
            _single(fn.filing_cabinet),
            _single(fn.plant),
            _table_group,
        ),
        extras=(
            (_desk_group, 1),
            (_single(fn.filing_cabinet), 2),
            (_single(fn.bookshelf), 2),
            (_single(fn.plant), 2),
            (_single(fn.floor_lamp), 2),
            (_single(fn.side_table), 2),
            (_single(fn.armchair), 2),
        ),
    ),
    RoomKind.BEDROOM: _Recipes(
        anchors=(
            _bed_group,
            _single(fn.wardrobe),
            _single(fn.dresser),
            _desk_group,
            _single(fn.plant),
        ),
        extras=(
            (_single(fn.rug), 1),
            (_single(fn.armchair), 2),
            (_single(fn.bookshelf), 2),
            (_single(fn.floor_lamp), 2),
            (_single(fn.ottoman), 1),
            (_single(fn.plant), 2),
            (_single(fn.side_table), 2),
        ),
    ),
}


def _member_world(member: Member, rotation: np.ndarray, translation: np.ndarray) -> PlacedPiece:
    local_r = rotation_z(member.yaw)
    local_t = np.array([member.offset[0], member.offset[1], 0.0])
    mesh = member.piece.mesh.transformed(rotation @ local_r, rotation @ local_t + translation)
    bounds = np.stack([mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)])
    return PlacedPiece(member.piece.name, mesh, bounds, member.piece.obstacle)


def _group_extent(group: Group) -> np.ndarray:
    """[2, 3] bounds of a group in its own frame."""
    placed = [_member_world(m, np.eye(3), np.zeros(3)) for m in group.members]
    return np.stack(
        [np.min([p.bounds[0] for p in placed], 0), np.max([p.bounds[1] for p in placed], 0)]
    )


class _Planner:
    """Places groups one by one, keeping what was placed; rejects overlaps."""

    def __init__(self, room: Room, config: SynthConfig, rng: np.random.Generator) -> None:
        self.room = room
        self.config = config
        self.rng = rng
        self.placed: list[PlacedPiece] = []

    def _fits(self, candidates: list[PlacedPiece]) -> bool:
        floors = (self.room.floor, self.room.alcove_floor)
        for piece in candidates:
            rect = piece.footprint
            if not any(f.contains(rect, 1e-3) for f in floors):
                return False
            others = [p for p in self.placed if p.obstacle == piece.obstacle]
            if any(rect.overlaps(p.footprint.inflated(_CLEARANCE)) for p in others):
                return False
            if piece.obstacle and any(rect.overlaps(z) for z in self.room.keep_clear):
                return False
        obstacles = [p.footprint for p in [*self.placed, *candidates] if p.obstacle]
        walkable = walkable_map(
            self.room.floor,
            obstacles,
            self.config.wall_margin_m,
            self.config.furniture_margin_m,
            cell=0.1,
        )
        return (
            walkable.area >= self.config.min_walkable_area_m2
            and walkable.clearance.max() >= self.config.min_open_radius_m
        )

    def _wall_pose(self, group: Group) -> tuple[np.ndarray, np.ndarray] | None:
        extent = _group_extent(group)
        span = extent[1, 0] - extent[0, 0]
        walls = [w for w in self.room.placement_walls() if w.length > span + 0.1]
        if not walls:
            return None
        weights = np.array([w.length for w in walls])
        # The alcove's back wall is short; weighting it up gets alcoves furnished too.
        weights[-1] *= 3.0 if walls[-1] is self.room.alcove_back else 1.0
        wall: Wall = walls[int(self.rng.choice(len(walls), p=weights / weights.sum()))]
        s = self.rng.uniform(-extent[0, 0] + 0.05, wall.length - extent[1, 0] - 0.05)
        return wall.frame(float(s), _WALL_GAP + self.rng.uniform(0.0, _MAX_STANDOFF))

    def _free_pose(self, group: Group) -> tuple[np.ndarray, np.ndarray]:
        extent = _group_extent(group)
        centre = (extent[0] + extent[1]) / 2
        target = self.rng.uniform([0.3, 0.3], [self.room.width - 0.3, self.room.depth - 0.3])
        middle = np.array([self.room.width / 2, self.room.depth / 2])
        # Free pieces turn their front (local +y) roughly towards the middle of the room.
        towards = np.arctan2(*(middle - target)[::-1]) - np.pi / 2
        rotation = rotation_z(float(towards + self.rng.uniform(-0.4, 0.4)))
        translation = np.array([target[0], target[1], 0.0]) - rotation @ np.array(
            [centre[0], centre[1], 0.0]
        )
        return rotation, translation

    def place(self, group: Group, tries: int = 40) -> int:
        """Try to place `group`; returns how many pieces it added (0 if none fit)."""
        for _ in range(tries):
            pose = (
                self._wall_pose(group)
                if group.placement == Placement.WALL
                else self._free_pose(group)
            )
            if pose is None:
                return 0
            candidates = [_member_world(m, *pose) for m in group.members]
            if self._fits(candidates):
                self.placed.extend(candidates)
                return len(candidates)
        return 0


def _wall_art(
    room: Room,
    placed: list[PlacedPiece],
    palette: Palette,
    rng: np.random.Generator,
    config: SynthConfig,
) -> list[MeshPart]:
    count = int(rng.integers(config.wall_art_count[0], config.wall_art_count[1] + 1))
    parts: list[MeshPart] = []
    blocked = [p.bounds for p in placed]
    for _ in range(60):
        if len(parts) == count:
            break
        index = int(rng.integers(4))
        wall = room.walls[index]
        w, h = rng.uniform(0.4, 1.0), rng.uniform(0.35, 0.8)
        s = rng.uniform(w / 2 + 0.2, wall.length - w / 2 - 0.2)
        z = rng.uniform(1.35, 1.7)
        spans = [(room.alcove.s0, room.alcove.s1)] if index == room.alcove.wall else []
        spans += [(room.door.s0 - 0.1, room.door.s1 + 0.1)] if index == room.door.wall else []
        if any(s + w / 2 > a - 0.1 and s - w / 2 < b + 0.1 for a, b in spans):
            continue
        if z + h / 2 > room.height - 0.15:
            continue
        rotation, translation = wall.frame(float(s))
        frame = (
            palette.wood(dark=bool(rng.random() < 0.5)) if rng.random() < 0.7 else palette.metal()
        )
        art = concatenate(
            [
                box_between([-w / 2, 0.0, z - h / 2], [w / 2, 0.03, z + h / 2], frame),
                box_between(
                    [-w / 2 + 0.04, 0.03, z - h / 2 + 0.04],
                    [w / 2 - 0.04, 0.034, z + h / 2 - 0.04],
                    palette.artwork(),
                ),
            ]
        ).transformed(rotation, translation)
        low, high = art.vertices.min(axis=0), art.vertices.max(axis=0)
        reach = np.concatenate([wall.inward * 0.3, [0.0]])
        low, high = np.minimum(low, low + reach), np.maximum(high, high + reach)
        if any(np.all(low < b[1]) and np.all(b[0] < high) for b in blocked):
            continue
        blocked.append(np.stack([low, high]))
        parts.append(art)
    return parts


def build_layout(kind: RoomKind, rng: np.random.Generator, config: SynthConfig) -> Layout:
    """A furnished room of `kind`, drawn from `rng`.

    Raises:
        RuntimeError: when no room with enough furniture and walkable floor was found.
    """
    recipes = _KINDS[RoomKind(kind)]
    low, high = config.furniture_count
    for _ in range(_LAYOUT_ATTEMPTS):
        palette = Palette(rng)
        room = build_room(rng, palette, config)
        target = int(rng.integers(low, high + 1))
        planner = _Planner(room, config, rng)
        count = 0
        for recipe in recipes.anchors:
            if count < high:
                count += planner.place(recipe(palette, rng))
        placed = np.zeros(len(recipes.extras))
        limits = np.array([limit for _, limit in recipes.extras])
        for _ in range(30):
            if count >= target or np.all(placed >= limits):
                break
            # Prefer extras the room has fewer of, so it gets variety rather than three lamps.
            weight = (placed < limits) / (1.0 + placed)
            choice = int(rng.choice(len(recipes.extras), p=weight / weight.sum()))
            group = recipes.extras[choice][0](palette, rng)
            if count + len(group.members) <= high:
                added = planner.place(group)
                count += added
                placed[choice] += added > 0
        if count < low:
            continue
        art = _wall_art(room, planner.placed, palette, rng, config)
        mesh = concatenate([room.mesh, *(p.mesh for p in planner.placed), *art])
        return Layout(RoomKind(kind), room, tuple(planner.placed), mesh, tuple(palette.materials))
    raise RuntimeError(
        f"could not furnish a {kind} room with {low} pieces in {_LAYOUT_ATTEMPTS} attempts"
    )
