"""Plane offsets of one view's layout from the rest of the scene, and the ray-cast depth.

Floor and ceiling are horizontal planes up . X = h whose heights come from the scene (global
planes, or camera heights). A vertical piece (a superpixel labelled wall) is a plane with the
frame axis a as normal, a_n . X = o; its offset comes from where it touches the floor (the
lowest pixel of each of its columns, when the pixel below is floor, lies on both planes) or
the ceiling (the highest pixel, when the pixel above is ceiling): those pixels' rays meet the
horizontal plane at points X, and o is the median of a_n . X. This places room walls and the
fronts of furniture standing on the floor alike. An offset within `snap_distance` of a global
plane with the same normal takes that plane's offset. Pieces with no contact take the offset of
the same-orientation neighbour they share the longest border with, or stay without depth.
With no ceiling height given, walls that have a floor contact give one at their ceiling contact.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from g4splat.layout.orientation import WALLS, Orientation, wall_axis


class OffsetSource(str, Enum):
    """Where a layout plane's offset came from."""

    SCENE = "scene"
    """Floor / ceiling heights given by the rest of the scene."""
    FLOOR_CONTACT = "floor_contact"
    CEILING_CONTACT = "ceiling_contact"
    SNAPPED = "snapped"
    """A contact offset replaced by a matching global plane's."""
    CONNECTED = "connected"
    """From the connected area of the same orientation the piece belongs to."""


@dataclass(frozen=True)
class LayoutPlane:
    """One plane of a view's layout, world frame: normal . X = offset.

    Attributes:
        region: superpixel id (-1 for the floor and ceiling); label: its Orientation.
        normal: [3] world unit normal (a frame axis); offset: scene units.
        source: where the offset came from; contacts: contact pixels behind it;
        spread: median absolute deviation of the contact offsets (scene units).
        confidence: in [0, 1].
    """

    region: int
    label: Orientation
    normal: np.ndarray
    offset: float
    source: OffsetSource
    contacts: int
    spread: float
    confidence: float


@dataclass(frozen=True)
class RoomHeights:
    """Heights along the frame's up axis (up . X), scene units.

    Attributes:
        floor: floor height, or None when unknown (then no layout depth at all).
        ceiling: ceiling height, or None (then estimated from wall contacts, if any).
        confidence: of the floor and ceiling heights, in [0, 1].
    """

    floor: float | None
    ceiling: float | None
    confidence: float


@dataclass(frozen=True)
class LayoutDepth:
    """One view's layout depth.

    Attributes:
        depth: [H, W] float32 z-depth, NaN where the layout says nothing.
        normals: [H, W, 3] float32 camera-frame unit normals facing the camera, NaN there too.
        confidence: [H, W] float32 in [0, 1] (0 where depth is NaN).
        labels: [H, W] uint8 Orientation used.
        planes: the planes that gave depth.
        ceiling: the ceiling height used (None when neither given nor estimated).
    """

    depth: np.ndarray
    normals: np.ndarray
    confidence: np.ndarray
    labels: np.ndarray
    planes: tuple[LayoutPlane, ...]
    ceiling: float | None


@dataclass(frozen=True)
class SnapPlane:
    """A global plane a layout wall may snap to: normal . X = offset (world, unit normal)."""

    normal: np.ndarray
    offset: float


@dataclass(frozen=True)
class _Offset:
    offset: float
    spread: float
    contacts: int
    source: OffsetSource


@dataclass(frozen=True)
class _Pieces:
    """Vertical pieces: each connected area of one wall label, cut by the superpixels.

    ids: [H, W] int piece per pixel (-1 none); label: [P] Orientation; component: [P] the
    connected area of each piece; component_ids: [H, W] int area per pixel (-1 none).
    """

    ids: np.ndarray
    label: tuple[Orientation, ...]
    component: np.ndarray
    component_ids: np.ndarray
    component_labels: tuple[Orientation, ...]

    @property
    def components(self) -> int:
        return len(self.component_labels)

    def component_label(self, c: int) -> Orientation:
        return self.component_labels[c]


def _wall_pieces(labels: np.ndarray, regions: np.ndarray) -> _Pieces:
    from scipy.ndimage import label as connected

    ids = np.full(labels.shape, -1, dtype=np.int64)
    component_ids = np.full(labels.shape, -1, dtype=np.int64)
    piece_labels: list[Orientation] = []
    component_labels: list[Orientation] = []
    piece_component: list[int] = []
    for wall in WALLS:
        comp, count = connected(labels == wall)
        inside = comp > 0
        component_ids[inside] = comp[inside] - 1 + len(component_labels)
        keys, inverse = np.unique(np.stack([comp[inside], regions[inside]], axis=1), axis=0, return_inverse=True)
        ids[inside] = inverse.ravel() + len(piece_labels)
        piece_component += (keys[:, 0] - 1 + len(component_labels)).tolist()
        piece_labels += [wall] * len(keys)
        component_labels += [wall] * count
    return _Pieces(ids, tuple(piece_labels), np.array(piece_component, dtype=np.int64), component_ids, tuple(component_labels))


def _ceiling_from_walls(
    whole: dict[int, _Offset],
    pieces: _Pieces,
    ceiling_mask: np.ndarray,
    centre: np.ndarray,
    dirs: np.ndarray,
    axes: np.ndarray,
    min_contacts: int,
) -> float | None:
    """Median height of the ceiling creases of the walls placed by their floor contact."""
    up = axes[2]
    tops = []
    for c, found in whole.items():
        if found.source is not OffsetSource.FLOOR_CONTACT:
            continue
        top = _contacts(pieces.component_ids == c, ceiling_mask, below=False)
        rays = 0.5 * (dirs + np.roll(dirs, 1, axis=0))[top]
        z = ray_plane_z(centre, rays, axes[wall_axis(pieces.component_label(c))], found.offset)
        tops.append((centre + z[:, None] * rays) @ up)
    heights = np.concatenate(tops) if tops else np.zeros(0)
    heights = heights[np.isfinite(heights) & (heights > centre @ up)]
    return float(np.median(heights)) if len(heights) >= min_contacts else None


def world_rays(K: np.ndarray, world_to_camera: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """(centre [3], directions [H, W, 3]): world rays through pixel centres whose camera z is 1,
    so centre + z * direction is the point at z-depth z."""
    R, t = world_to_camera[:3, :3], world_to_camera[:3, 3]
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    pix = np.stack([u, v, np.ones_like(u)], axis=-1)
    return -R.T @ t, (pix @ np.linalg.inv(K).T) @ R


def ray_plane_z(centre: np.ndarray, directions: np.ndarray, normal: np.ndarray, offset: float) -> np.ndarray:
    """[...] z-depth where rays meet normal . X = offset; NaN behind the camera or parallel."""
    denom = directions @ normal
    with np.errstate(divide="ignore", invalid="ignore"):
        z = (offset - centre @ normal) / denom
    return np.where(np.isfinite(z) & (z > 0), z, np.nan)


def attached_to_edge(mask: np.ndarray, *, bottom: bool, band: float) -> np.ndarray:
    """[H, W] bool: the connected parts of `mask` that reach the bottom (or top) `band` share
    of the image's rows."""
    from scipy.ndimage import label as connected

    parts, count = connected(mask)
    if count == 0:
        return mask.copy()
    rows = max(1, int(round(band * mask.shape[0])))
    edge = parts[-rows:] if bottom else parts[:rows]
    keep = np.zeros(count + 1, dtype=bool)
    keep[np.unique(edge)] = True
    keep[0] = False
    return keep[parts]


def _contacts(mask: np.ndarray, other: np.ndarray, below: bool) -> np.ndarray:
    """[H, W] bool: per column, the lowest (below=True) or highest pixel of `mask` whose next
    pixel down (or up) is in `other`."""
    h = mask.shape[0]
    rows = np.arange(h)[:, None]
    if below:
        edge = mask & np.vstack([other[1:], np.zeros((1, mask.shape[1]), bool)])
        last = np.where(mask.any(axis=0), h - 1 - np.argmax(mask[::-1], axis=0), -1)
        return edge & (rows == last[None])
    edge = mask & np.vstack([np.zeros((1, mask.shape[1]), bool), other[:-1]])
    first = np.where(mask.any(axis=0), np.argmax(mask, axis=0), -1)
    return edge & (rows == first[None])


def _robust(values: np.ndarray) -> tuple[float, float]:
    med = float(np.median(values))
    return med, float(np.median(np.abs(values - med)))



def _border_lengths(regions: np.ndarray) -> dict[tuple[int, int], int]:
    pairs: dict[tuple[int, int], int] = {}
    for a, b in ((regions[:, :-1], regions[:, 1:]), (regions[:-1], regions[1:])):
        diff = a != b
        lo = np.minimum(a[diff], b[diff])
        hi = np.maximum(a[diff], b[diff])
        keys, counts = np.unique(np.stack([lo, hi], axis=1), axis=0, return_counts=True)
        for (x, y), c in zip(keys.tolist(), counts.tolist()):
            pairs[(x, y)] = pairs.get((x, y), 0) + c
    return pairs


def layout_depth(
    *,
    labels: np.ndarray,
    support: np.ndarray,
    regions: np.ndarray,
    K: np.ndarray,
    world_to_camera: np.ndarray,
    axes: np.ndarray,
    heights: RoomHeights,
    snap_planes: tuple[SnapPlane, ...] = (),
    min_contacts: int,
    min_contact_share: float,
    max_relative_spread: float,
    snap_distance: float,
    snap_angle_deg: float,
    connected_confidence: float,
    box_tolerance: float,
    edge_band: float = 0.05,
    detached_confidence: float = 0.5,
) -> LayoutDepth:
    """Ray-cast depth of a view's layout.

    Args:
        labels: [H, W] uint8 Orientation per pixel (constant over each region for walls).
        support: [H, W] float32 orientation support in [0, 1] (`OrientationMap.support`).
        regions: [H, W] int superpixel ids (>= 0).
        K: [3, 3]; world_to_camera: [4, 4].
        axes: [3, 3] Manhattan frame rows (x, y, up).
        heights: floor and ceiling heights along up.
        snap_planes: global planes walls may snap to.
        min_contacts: a piece or connected area needs this many contact columns for an offset.
        min_contact_share: a piece (a superpixel of an area) also needs contacts in this share
            of the columns it spans, or it takes its area's offset: a sliver under the ceiling
            or a wall strip above furniture says little about its own plane.
        max_relative_spread: contact offsets whose MAD exceeds this fraction of the camera's
            distance to the plane are too scattered (a piece that is not one plane).
        snap_distance: scene units; snap_angle_deg: the normal test of snapping.
        connected_confidence: confidence factor of offsets taken from the connected area.
        edge_band: floor (ceiling) areas must reach this fraction of the image height from its
            bottom (top) edge to place walls; detached_confidence: the confidence factor of the
            floor and ceiling pixels of the areas that do not.
        box_tolerance: pixels whose depth lies beyond the room's box (`_box_depth`) by more
            than this fraction are mislabelled (a ceiling label bleeding down the image border,
            a wall placed behind the room's) and get no depth.
    Returns:
        LayoutDepth.
    """
    h, w = labels.shape
    up = axes[2]
    centre, dirs = world_rays(np.asarray(K, np.float64), np.asarray(world_to_camera, np.float64), w, h)
    R = np.asarray(world_to_camera, np.float64)[:3, :3]
    depth = np.full((h, w), np.nan)
    normal_w = np.full((h, w, 3), np.nan)
    confidence = np.zeros((h, w))
    planes: list[LayoutPlane] = []
    if heights.floor is None:
        return _finish(depth, normal_w, confidence, labels, planes, heights.ceiling, R, dirs)
    floor_z = ray_plane_z(centre, dirs, up, heights.floor)
    # The floor runs under the camera to the image's bottom edge and the ceiling over it to the
    # top edge; horizontal areas cut off from that edge are mostly table tops, seats and beds,
    # whose pixels would place walls behind them far off: they give no contact and weak depth.
    floor_all = labels == Orientation.FLOOR
    ceiling_all = labels == Orientation.CEILING
    floor = attached_to_edge(floor_all, bottom=True, band=edge_band)
    ceiling_mask = attached_to_edge(ceiling_all, bottom=False, band=edge_band)
    centre_up = float(centre @ up)

    pieces = _wall_pieces(labels, regions)
    # A crease lies between a piece's last pixel and the next one, half a pixel on.
    crease_below = 0.5 * (dirs + np.roll(dirs, -1, axis=0))
    crease_above = 0.5 * (dirs + np.roll(dirs, 1, axis=0))

    def fit(
        mask: np.ndarray, label: Orientation, horizontal: np.ndarray, height: float, below: bool, share: float
    ) -> _Offset | None:
        n = axes[wall_axis(label)]
        contact = _contacts(mask, horizontal, below)
        rays = crease_below if below else crease_above
        z = ray_plane_z(centre, rays[contact], up, height)
        finite = np.isfinite(z)
        if finite.sum() < max(min_contacts, share * mask.any(axis=0).sum()):
            return None
        offset, spread = _robust((centre + z[finite, None] * rays[contact][finite]) @ n)
        if spread > max_relative_spread * max(abs(offset - centre @ n), 1e-9):
            return None
        source = OffsetSource.FLOOR_CONTACT if below else OffsetSource.CEILING_CONTACT
        return _Offset(offset, spread, int(finite.sum()), source)

    def fit_all(keys, mask_of, label_of, found: dict, share: float) -> None:
        for key in keys:
            if key in found:
                continue
            result = fit(mask_of(key), label_of(key), floor, heights.floor, True, share)
            if result is None and ceiling_height is not None:
                result = fit(mask_of(key), label_of(key), ceiling_mask, ceiling_height, False, share)
            if result is not None:
                found[key] = result

    ceiling_height = heights.ceiling
    own: dict[int, _Offset] = {}
    whole: dict[int, _Offset] = {}
    fit_all(range(len(pieces.label)), lambda i: pieces.ids == i, lambda i: pieces.label[i], own, min_contact_share)
    fit_all(range(pieces.components), lambda c: pieces.component_ids == c, pieces.component_label, whole, 0.0)
    if ceiling_height is None:
        ceiling_height = _ceiling_from_walls(whole, pieces, ceiling_mask, centre, dirs, axes, min_contacts)
        if ceiling_height is not None:
            fit_all(range(len(pieces.label)), lambda i: pieces.ids == i, lambda i: pieces.label[i], own, min_contact_share)
            fit_all(range(pieces.components), lambda c: pieces.component_ids == c, pieces.component_label, whole, 0.0)
    ceiling_z = ray_plane_z(centre, dirs, up, ceiling_height) if ceiling_height is not None else np.full((h, w), np.nan)
    offsets: dict[int, _Offset] = {}
    for i in range(len(pieces.label)):
        area = whole.get(int(pieces.component[i]))
        # Furniture stands on the floor; under the ceiling, a piece is part of its wall.
        if i in own and (own[i].source is OffsetSource.FLOOR_CONTACT or area is None):
            offsets[i] = own[i]
        elif pieces.component[i] in whole:
            found = whole[pieces.component[i]]
            offsets[i] = _Offset(found.offset, found.spread, 0, OffsetSource.CONNECTED)
    for i, found in list(offsets.items()):
        n = axes[wall_axis(pieces.label[i])]
        for snap in snap_planes:
            cosine = float(snap.normal @ n)
            if abs(cosine) < np.cos(np.radians(snap_angle_deg)):
                continue
            snapped = float(np.sign(cosine) * snap.offset)
            if abs(snapped - found.offset) <= snap_distance:
                offsets[i] = _Offset(snapped, found.spread, found.contacts, OffsetSource.SNAPPED)
                break

    horizontal = ((floor_all, floor, floor_z, heights.floor), (ceiling_all, ceiling_mask, ceiling_z, ceiling_height))
    for mask, attached, z, height in horizontal:
        if height is None:
            continue
        take = mask & np.isfinite(z)
        depth[take] = z[take]
        normal_w[take] = up
        factor = np.where(attached, 1.0, detached_confidence)
        confidence[take] = (heights.confidence * support * factor)[take]
        label = Orientation.FLOOR if mask is floor_all else Orientation.CEILING
        planes.append(LayoutPlane(-1, label, up, float(height), OffsetSource.SCENE, 0, 0.0, heights.confidence))
    for i, found in offsets.items():
        offset, spread, count, source = found.offset, found.spread, found.contacts, found.source
        label = pieces.label[i]
        n = axes[wall_axis(label)]
        mask = pieces.ids == i
        z = ray_plane_z(centre, dirs[mask], n, offset)
        ok = np.isfinite(z)
        # Pieces cannot hang below the floor or above the ceiling.
        heights_at = (centre + np.nan_to_num(z)[:, None] * dirs[mask]) @ up
        ok &= heights_at >= heights.floor - 0.02 * abs(centre_up - heights.floor)
        if ceiling_height is not None:
            ok &= heights_at <= ceiling_height + 0.02 * abs(ceiling_height - centre_up)
        distance = max(abs(offset - centre @ n), 1e-9)
        if source is OffsetSource.SNAPPED:
            plane_confidence = 1.0
        elif source is OffsetSource.CONNECTED:
            plane_confidence = connected_confidence
        else:
            plane_confidence = float(np.clip(1.0 - spread / (max_relative_spread * distance), 0.0, 1.0))
        plane_confidence *= heights.confidence
        idx = np.flatnonzero(mask.ravel())[ok]
        depth.ravel()[idx] = z[ok]
        normal_w.reshape(-1, 3)[idx] = n
        confidence.ravel()[idx] = plane_confidence * support.ravel()[idx]
        planes.append(LayoutPlane(i, label, n, float(offset), source, count, float(spread), plane_confidence))
    area_planes = [
        LayoutPlane(-1, pieces.component_label(c), axes[wall_axis(pieces.component_label(c))], f.offset, f.source, f.contacts, f.spread, 1.0)
        for c, f in whole.items()
    ]
    box = _box_depth(planes + area_planes, centre, dirs, up)
    outside = np.isfinite(depth) & (depth > (1.0 + box_tolerance) * box)
    depth[outside] = np.nan
    return _finish(depth, normal_w, confidence, labels, planes, ceiling_height, R, dirs)


def _box_depth(planes: list[LayoutPlane], centre: np.ndarray, dirs: np.ndarray, up: np.ndarray) -> np.ndarray:
    """[H, W] z-depth of the room's box: the nearest of the floor, the ceiling and, per wall
    normal and side of the camera, the farthest wall placed by a contact or a snap (inf where
    none bounds the ray). Seen from inside, nothing of the room lies beyond it."""
    bounds: dict[tuple[int, bool], LayoutPlane] = {}
    box = np.full(dirs.shape[:2], np.inf)
    for plane in planes:
        if plane.label in (Orientation.FLOOR, Orientation.CEILING):
            box = np.fmin(box, ray_plane_z(centre, dirs, up, plane.offset))
            continue
        if plane.source is OffsetSource.CONNECTED:
            continue
        distance = plane.offset - float(centre @ plane.normal)
        key = (wall_axis(plane.label), distance > 0)
        held = bounds.get(key)
        if held is None or abs(distance) > abs(held.offset - float(centre @ held.normal)):
            bounds[key] = plane
    for plane in bounds.values():
        box = np.fmin(box, ray_plane_z(centre, dirs, plane.normal, plane.offset))
    return np.where(np.isfinite(box), box, np.inf)


def _finish(depth, normal_w, confidence, labels, planes, ceiling, R, dirs) -> LayoutDepth:
    normals = normal_w @ R.T
    rays_c = dirs @ R.T
    flip = np.sum(normals * rays_c, axis=-1) > 0
    normals[flip] *= -1
    valid = np.isfinite(depth)
    normals[~valid] = np.nan
    confidence = np.where(valid, confidence, 0.0)
    return LayoutDepth(
        depth=depth.astype(np.float32),
        normals=normals.astype(np.float32),
        confidence=confidence.astype(np.float32),
        labels=labels.astype(np.uint8),
        planes=tuple(planes),
        ceiling=ceiling,
    )
