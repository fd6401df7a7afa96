"""A handheld-like camera path through a furnished room.

The walker goes from one random waypoint of the walkable floor to the next along routes that
keep to the middle of the free space; the walk is smoothed and sampled at equal path length.
The camera turns slowly towards open views across the room, roughly where it walks, with a
slow yaw sweep on top; it wanders in pitch and height and jitters in roll.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from g4splat_shared.camera import Camera, look_at
from scipy.ndimage import gaussian_filter1d
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from g4splat.synth.config import SynthConfig
from g4splat.synth.floorplan import WalkableMap
from g4splat.synth.render import SceneRaycaster

# The walk is resampled this finely, then smoothed over this length: people do not turn
# on the spot.
_STEP_M = 0.02
_SMOOTHING_M = 0.3
# Viewing directions are searched in 5 degree steps; a view this deep counts as fully open
# (a room is about 5 m across).
_YAW_BINS = 72
_OPEN_DEPTH_M = 4.0
# Pull on the viewing direction of the walking direction, and of a preferred direction
# that turns steadily along the path, so that the views cover every side of the room.
_HEADING_WEIGHT = 0.15
_PAN_WEIGHT = 0.3
# Routes pay extra near obstacles (cost x (1 + pull / clearance)), so they keep to the
# middle of the free floor; waypoints are at least a metre apart.
_CENTRELINE_PULL_M = 0.3
_MIN_LEG_M = 1.0
_MAX_LEGS = 200
# Clearance is checked on depth images this many times smaller than the views.
_CHECK_DOWNSCALE = 8


@dataclass(frozen=True)
class PathPlan:
    """Camera positions and angles along the path.

    Attributes:
        positions: [V, 3] camera centres (metres); yaw: [V] heading of the optical axis about
        +z from +x; pitch: [V] elevation (negative looks down); roll: [V] about the optical
        axis; all angles in radians.
    """

    positions: np.ndarray
    yaw: np.ndarray
    pitch: np.ndarray
    roll: np.ndarray

    def world_to_camera(self) -> np.ndarray:
        """[V, 4, 4] poses, OpenCV axes."""
        out = []
        for p, yaw, pitch, roll in zip(
            self.positions, self.yaw, self.pitch, self.roll, strict=True
        ):
            forward = np.array(
                [np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), np.sin(pitch)]
            )
            pose = look_at(p, p + forward, np.array([0.0, 0.0, 1.0]))
            c, s = np.cos(roll), np.sin(roll)
            spin = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            pose[:3, :3] = spin @ pose[:3, :3]
            pose[:3, 3] = -pose[:3, :3] @ p
            out.append(pose)
        return np.stack(out)


def wander(rng: np.random.Generator, count: int, period: float) -> np.ndarray:
    """[count] smooth values in [-1, 1]: three sinusoids of periods near `period` samples."""
    i = np.arange(count, dtype=np.float64)
    total = np.zeros(count)
    amplitudes = rng.uniform(0.5, 1.0, 3)
    for a in amplitudes:
        p = period * rng.uniform(0.6, 1.6)
        total += a * np.sin(2 * np.pi * i / p + rng.uniform(0, 2 * np.pi))
    return total / amplitudes.sum()


def _floor_graph(walkable: WalkableMap) -> tuple[csr_matrix, np.ndarray]:
    """The walkable cells as a graph with 8-neighbour edges that cost more near obstacles.

    Returns:
        graph: [K, K] sparse edge costs; centres: [K, 2] cell centres (node order).
    """
    mask = walkable.mask
    index = np.full(mask.shape, -1, dtype=np.int64)
    iy, ix = np.nonzero(mask)
    index[iy, ix] = np.arange(len(iy))
    clearance = walkable.clearance[iy, ix]
    rows, cols, costs = [], [], []
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        ny, nx = iy + dy, ix + dx
        ok = (ny >= 0) & (ny < mask.shape[0]) & (nx >= 0) & (nx < mask.shape[1])
        ok[ok] &= mask[ny[ok], nx[ok]]
        a, b = index[iy[ok], ix[ok]], index[ny[ok], nx[ok]]
        near = np.minimum(clearance[a], clearance[b])
        step = walkable.cell * np.hypot(dx, dy)
        rows.append(a)
        cols.append(b)
        costs.append(step * (1.0 + _CENTRELINE_PULL_M / np.maximum(near, walkable.cell)))
    rows_, cols_, costs_ = (np.concatenate(x) for x in (rows, cols, costs))
    graph = csr_matrix(
        (
            np.concatenate([costs_, costs_]),
            (np.concatenate([rows_, cols_]), np.concatenate([cols_, rows_])),
        ),
        shape=(len(iy), len(iy)),
    )
    return graph, walkable.cells()


def waypoint_walk(
    walkable: WalkableMap, length: float, rng: np.random.Generator
) -> np.ndarray | None:
    """A walk of at least `length` metres through random waypoints of the walkable floor.

    Legs between waypoints follow the cheapest route on the floor graph, which keeps to the
    middle of the free space; the next waypoint is drawn preferring to keep going forward,
    as a person scanning a room does.

    Returns:
        [M, 2] points along the walk, or None when the floor is too small to walk.
    """
    graph, centres = _floor_graph(walkable)
    clearance = walkable.clearance_at(centres)
    if len(centres) < 2:
        return None
    stops = np.nonzero(clearance >= min(0.3, 0.6 * clearance.max()))[0]
    current = int(stops[rng.integers(len(stops))])
    points = [centres[current]]
    walked = 0.0
    heading: np.ndarray | None = None
    for _ in range(_MAX_LEGS):
        if walked >= length:
            return np.asarray(points)
        cost, previous = dijkstra(graph, indices=current, return_predecessors=True)
        offsets = centres[stops] - centres[current]
        distance = np.linalg.norm(offsets, axis=1)
        usable = np.isfinite(cost[stops]) & (distance >= _MIN_LEG_M)
        if not np.any(usable):
            return None
        weight = usable.astype(np.float64)
        if heading is not None:
            ahead = (offsets @ heading) / np.maximum(distance, 1e-9)
            weight *= np.exp(2.0 * ahead)
        target = int(stops[rng.choice(len(stops), p=weight / weight.sum())])
        leg = [target]
        while leg[-1] != current:
            leg.append(int(previous[leg[-1]]))
        route = centres[leg[::-1]]
        walked += float(np.linalg.norm(np.diff(route, axis=0), axis=1).sum())
        points.extend(route[1:])
        heading = route[-1] - route[max(len(route) - 6, 0)]
        heading = heading / max(float(np.linalg.norm(heading)), 1e-9)
        current = target
    return None


def _polyline_length(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def _resample(points: np.ndarray, count: int, spacing: float) -> np.ndarray | None:
    """[count, 2] points `spacing` apart along the polyline `points`, or None if too short."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    targets = np.arange(count) * spacing
    if arc[-1] < targets[-1]:
        return None
    return np.column_stack(
        [np.interp(targets, arc, points[:, 0]), np.interp(targets, arc, points[:, 1])]
    )


def look_scores(
    positions: np.ndarray,
    pitch: np.ndarray,
    raycaster: SceneRaycaster,
    fov_x: float,
    furnishing: np.ndarray,
    bins: int = _YAW_BINS,
) -> np.ndarray:
    """How much a view from each position towards each yaw shows, in [0, 1].

    Args:
        positions: [V, 3] camera centres; pitch: [V] radians; fov_x: horizontal field of view
        (radians); furnishing: [T] bool, True for triangles that are not bare room shell;
        bins: yaw directions, evenly around the circle from yaw 0 (+x).
    Returns:
        [V, bins] over a 9 x 3 fan of rays filling the view: half the mean distance seen
        (capped at `_OPEN_DEPTH_M`, divided by it: small facing a wall) plus half the share
        of rays that land on furniture (small facing an empty corner).
    """
    yaw = np.arange(bins) * 2 * np.pi / bins
    du = np.linspace(-0.4, 0.4, 9) * fov_x
    dv = np.linspace(-0.25, 0.25, 3) * fov_x
    ray_yaw = yaw[None, :, None, None] + du[None, None, :, None]
    ray_pitch = pitch[:, None, None, None] + dv[None, None, None, :]
    ray_yaw, ray_pitch = np.broadcast_arrays(ray_yaw, ray_pitch)
    directions = np.stack(
        [
            np.cos(ray_pitch) * np.cos(ray_yaw),
            np.cos(ray_pitch) * np.sin(ray_yaw),
            np.sin(ray_pitch),
        ],
        axis=-1,
    )
    origins = np.broadcast_to(positions[:, None, None, None, :], directions.shape)
    hits = raycaster.cast(origins.reshape(-1, 3), directions.reshape(-1, 3))
    seen = np.minimum(np.where(hits.hit, hits.t, _OPEN_DEPTH_M), _OPEN_DEPTH_M) / _OPEN_DEPTH_M
    on_furniture = hits.hit & furnishing[np.maximum(hits.triangle, 0)]
    shape = (len(positions), bins, -1)
    return 0.5 * seen.reshape(shape).mean(axis=2) + 0.5 * on_furniture.reshape(shape).mean(axis=2)


def smooth_yaw_track(score: np.ndarray, max_step_bins: int, step_penalty: float) -> np.ndarray:
    """The yaw-bin sequence with the highest total score whose steps stay small (Viterbi).

    Args:
        score: [V, B] reward of looking towards bin b from view v (bins wrap around).
        max_step_bins: largest change of bin between consecutive views.
        step_penalty: cost per bin of change.
    Returns:
        [V] bin indices.
    """
    views, bins = score.shape
    total = score[0].copy()
    back = np.zeros((views, bins), dtype=np.int64)
    steps = np.arange(-max_step_bins, max_step_bins + 1)
    for v in range(1, views):
        candidates = np.stack([np.roll(total, s) - step_penalty * abs(s) for s in steps])
        best = np.argmax(candidates, axis=0)
        back[v] = (np.arange(bins) - steps[best]) % bins
        total = candidates[best, np.arange(bins)] + score[v]
    track = np.zeros(views, dtype=np.int64)
    track[-1] = int(np.argmax(total))
    for v in range(views - 1, 0, -1):
        track[v - 1] = back[v, track[v]]
    return track


def plan_path(
    walkable: WalkableMap,
    views: int,
    rng: np.random.Generator,
    config: SynthConfig,
    raycaster: SceneRaycaster,
    fov_x: float,
    furnishing: np.ndarray,
) -> PathPlan | None:
    """One try at a path of `views` cameras; None when the walk got stuck or left the floor.

    Where the camera looks trades four wishes: see far into the room and its furniture
    (`look_scores`; `furnishing` [T] marks the triangles that are not bare walls, floor or
    ceiling), look roughly where one walks, look around the whole room over the path
    (`config.look_around_turns`), and turn slowly (at most 10 degrees per view before the
    sweep).
    """
    length = (views - 1) * config.view_spacing_m
    raw = waypoint_walk(walkable, length + 4 * _SMOOTHING_M, rng)
    if raw is None:
        return None
    steps = int(np.ceil(_polyline_length(raw) / _STEP_M))
    fine = _resample(raw, steps, _STEP_M)
    if fine is None:
        return None
    smooth = np.column_stack(
        [gaussian_filter1d(fine[:, k], _SMOOTHING_M / _STEP_M, mode="nearest") for k in range(2)]
    )
    xy = _resample(smooth, views, config.view_spacing_m)
    if xy is None or not np.all(walkable.walkable(xy)):
        return None
    low, high = np.radians(config.pitch_degrees)
    pitch = (low + high) / 2 + (high - low) / 2 * wander(rng, views, 40.0)
    roll = np.radians(config.roll_jitter_degrees) * wander(rng, views, 15.0)
    h_low, h_high = config.camera_height_m
    height = (h_low + h_high) / 2 + (h_high - h_low) / 2 * wander(rng, views, 60.0)
    positions = np.column_stack([xy, height])

    tangent = np.gradient(xy, axis=0)
    heading = np.arctan2(tangent[:, 1], tangent[:, 0])
    bin_yaw = np.arange(_YAW_BINS) * 2 * np.pi / _YAW_BINS
    score = look_scores(positions, pitch, raycaster, fov_x, furnishing)
    score += _HEADING_WEIGHT * np.cos(bin_yaw[None, :] - heading[:, None])
    pan = rng.uniform(0, 2 * np.pi) + rng.choice([-1.0, 1.0]) * 2 * np.pi * (
        config.look_around_turns * np.arange(views) / views
    )
    score += _PAN_WEIGHT * np.cos(bin_yaw[None, :] - pan[:, None])
    track = smooth_yaw_track(score, max_step_bins=2, step_penalty=0.01)
    yaw = gaussian_filter1d(np.unwrap(bin_yaw[track]), 2.0, mode="nearest")
    yaw += np.radians(config.yaw_sweep_degrees) * np.sin(
        2 * np.pi * np.arange(views) / config.yaw_sweep_period_views + rng.uniform(0, 2 * np.pi)
    )
    return PathPlan(positions, yaw, pitch, roll)


def has_clearance(cameras: list[Camera], raycaster: SceneRaycaster, min_clearance: float) -> bool:
    """Whether every camera is `min_clearance` from all surfaces and sees none closer.

    Depth is checked on images downsampled 8x; a miss (a ray leaving the room) fails too.
    """
    centres = np.stack([c.center for c in cameras])
    if np.any(raycaster.distance(centres) < min_clearance):
        return False
    for camera in cameras:
        small = camera.resized(
            max(camera.width // _CHECK_DOWNSCALE, 8), max(camera.height // _CHECK_DOWNSCALE, 6)
        )
        depth = raycaster.depth(small)
        if np.any(depth <= 0) or depth.min() < min_clearance:
            return False
    return True
