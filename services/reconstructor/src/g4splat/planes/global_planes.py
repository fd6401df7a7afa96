"""Global 3D planes: local planes of all views merged through the scene points they share.

Two planes merge when they share enough scene points (more than `overlap_threshold` of
either set, as in G4Splat's `merge_global_3Dplane.py`) AND their geometry agrees: normals
within `max_normal_angle` and each centroid within `max_offset` of the other plane. The
released code has only the overlap test, which lets perpendicular walls merge through the
points of their shared edge and parallel surfaces merge through depth noise.

Global plane ids persist: `merge_planes(previous=...)` keeps every previous plane's id and
members, adds the local planes of new views to them or to new planes numbered from
`next_id`, and the final pass merges a younger plane into an older one, so an id, once
given, always names the same surface (the generative loop adds views this way).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from g4splat_shared.atomic import atomic_write_json

from g4splat.planes.config import MergeConfig
from g4splat.planes.ransac_fit import Plane, least_squares_plane


@dataclass(frozen=True, order=True)
class PlaneRef:
    """A local plane: the view (image name) and its label in that view's plane mask."""

    view: str
    local_id: int


@dataclass(frozen=True)
class LocalPlane:
    """One view's plane as the merge sees it.

    Attributes:
        ref: which view and label.
        point_ids: sorted unique int64 indices of the scene points on it (`associate_points`).
        plane: its geometry in world coordinates, normal facing its camera.
    """

    ref: PlaneRef
    point_ids: np.ndarray
    plane: Plane


@dataclass(frozen=True)
class GlobalPlane:
    """A surface seen by one or more views.

    Attributes:
        id: stable id.
        members: the local planes merged into it, sorted.
        point_ids: union of the members' scene points.
        plane: geometry of those points (least squares; the fit stage refines it by RANSAC).
    """

    id: int
    members: tuple[PlaneRef, ...]
    point_ids: np.ndarray
    plane: Plane

    @property
    def views(self) -> tuple[str, ...]:
        return tuple(sorted({m.view for m in self.members}))


@dataclass(frozen=True)
class GlobalPlanes:
    """All global planes, by increasing id, and the id the next new plane gets."""

    planes: tuple[GlobalPlane, ...]
    next_id: int

    def membership(self) -> dict[PlaneRef, int]:
        """Local plane -> id of the global plane holding it."""
        return {m: p.id for p in self.planes for m in p.members}

    def state(self) -> SavedMembership:
        """The merge state a later `merge_planes(previous=...)` continues from."""
        return SavedMembership(members={p.id: p.members for p in self.planes}, next_id=self.next_id)

    def save(self, path: Path) -> Path:
        """Write ids and members (the merge state a later call resumes from) atomically."""
        doc = {
            "next_id": self.next_id,
            "planes": [{"id": p.id, "members": [[m.view, m.local_id] for m in p.members]} for p in self.planes],
        }
        return atomic_write_json(Path(path), doc)


@dataclass(frozen=True)
class SavedMembership:
    """What `GlobalPlanes.save` wrote: ids, members and next_id, without geometry."""

    members: dict[int, tuple[PlaneRef, ...]]
    next_id: int

    @classmethod
    def load(cls, path: Path) -> SavedMembership:
        doc = json.loads(Path(path).read_text())
        members = {int(p["id"]): tuple(PlaneRef(str(v), int(i)) for v, i in p["members"]) for p in doc["planes"]}
        return cls(members=members, next_id=int(doc["next_id"]))


def overlap(a: np.ndarray, b: np.ndarray) -> float:
    """|a and b| / min(|a|, |b|) of two sorted unique index arrays (0 when either is empty)."""
    if len(a) == 0 or len(b) == 0:
        return 0.0
    shared = np.intersect1d(a, b, assume_unique=True).size
    return shared / min(len(a), len(b))


def geometry_agrees(a: Plane, b: Plane, *, max_normal_angle: float, max_offset: float) -> bool:
    """Normals within `max_normal_angle` degrees (same orientation) and each centroid within
    `max_offset` of the other plane."""
    if float(a.normal @ b.normal) < np.cos(np.radians(max_normal_angle)):
        return False
    return abs(float(a.distances(b.centroid[None])[0])) <= max_offset and abs(
        float(b.distances(a.centroid[None])[0])
    ) <= max_offset


def can_merge(a: Plane, a_ids: np.ndarray, b: Plane, b_ids: np.ndarray, config: MergeConfig, max_offset: float) -> bool:
    """The merge rule (module docstring); `max_offset` is config.max_offset in scene units."""
    if overlap(a_ids, b_ids) <= config.overlap_threshold:
        return False
    return geometry_agrees(a, b, max_normal_angle=config.max_normal_angle, max_offset=max_offset)


def plane_of_points(points: np.ndarray, point_ids: np.ndarray, members: Sequence[LocalPlane]) -> Plane:
    """Least-squares plane of the scene points `point_ids`, oriented like the members' normals.

    With fewer than 3 points, the members' mean normal through their mean centroid.
    """
    mean_normal = np.sum([m.plane.normal for m in members], axis=0)
    mean_normal = mean_normal / max(np.linalg.norm(mean_normal), 1e-12)
    if len(point_ids) >= 3:
        return least_squares_plane(points[point_ids]).oriented(mean_normal)
    centroid = np.mean([m.plane.centroid for m in members], axis=0)
    return Plane(normal=mean_normal, offset=float(mean_normal @ centroid), centroid=centroid)


@dataclass
class _Group:
    id: int
    members: list[LocalPlane]
    point_ids: np.ndarray
    plane: Plane

    def absorb(self, others: Sequence[LocalPlane], points: np.ndarray) -> None:
        self.members.extend(others)
        self.point_ids = np.union1d(self.point_ids, np.concatenate([o.point_ids for o in others])).astype(np.int64)
        self.plane = plane_of_points(points, self.point_ids, self.members)


def merge_planes(
    local_planes: Sequence[LocalPlane],
    points: np.ndarray,
    config: MergeConfig,
    *,
    unit_scale: float = 1.0,
    previous: SavedMembership | None = None,
) -> GlobalPlanes:
    """Merge local planes into global planes.

    Previous global planes are rebuilt first from their members found in `local_planes`
    (their point sets recomputed against the current cloud); the other local planes then join,
    in the given order, the global plane they can merge with sharing the most points, or start
    a new one; a final pass merges global planes pairwise until none can.

    Args:
        local_planes: every view's local planes (old views and new ones), in view order.
        points: [N, 3] the scene cloud the point ids index.
        config: merge thresholds.
        unit_scale: scene units per metre-threshold unit (`max_offset` x this).
        previous: the state of an earlier merge; None starts from scratch.
    Returns:
        GlobalPlanes by increasing id.
    """
    max_offset = config.max_offset * unit_scale
    by_ref = {lp.ref: lp for lp in local_planes}
    groups: list[_Group] = []
    taken: set[PlaneRef] = set()
    next_id = 0
    if previous is not None:
        next_id = previous.next_id
        for gid in sorted(previous.members):
            members = [by_ref[r] for r in previous.members[gid] if r in by_ref]
            if not members:
                continue
            ids = np.unique(np.concatenate([m.point_ids for m in members])).astype(np.int64)
            groups.append(_Group(gid, members, ids, plane_of_points(points, ids, members)))
            taken.update(m.ref for m in members)
    for lp in local_planes:
        if lp.ref in taken:
            continue
        candidates = [g for g in groups if can_merge(g.plane, g.point_ids, lp.plane, lp.point_ids, config, max_offset)]
        if candidates:
            best = max(candidates, key=lambda g: (overlap(g.point_ids, lp.point_ids), -g.id))
            best.absorb([lp], points)
        else:
            groups.append(_Group(next_id, [lp], lp.point_ids.astype(np.int64), lp.plane))
            next_id += 1
    merged = True
    while merged:
        merged = False
        groups.sort(key=lambda g: g.id)
        for i, gi in enumerate(groups):
            for gj in groups[i + 1 :]:
                if can_merge(gi.plane, gi.point_ids, gj.plane, gj.point_ids, config, max_offset):
                    gi.absorb(gj.members, points)
                    groups.remove(gj)
                    merged = True
                    break
            if merged:
                break
    planes = tuple(
        GlobalPlane(id=g.id, members=tuple(sorted(m.ref for m in g.members)), point_ids=g.point_ids, plane=g.plane)
        for g in sorted(groups, key=lambda g: g.id)
    )
    return GlobalPlanes(planes=planes, next_id=next_id)

