"""Local planes merged into global planes: through shared points, and only when coplanar."""

from __future__ import annotations

import numpy as np
import pytest
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at

from g4splat.planes.association import associate_points, view_local_planes
from g4splat.planes.config import MergeConfig
from g4splat.planes.global_planes import (
    GlobalPlanes,
    LocalPlane,
    PlaneRef,
    SavedMembership,
    can_merge,
    merge_planes,
    overlap,
)
from g4splat.planes.plane_depth import ray_plane_depth
from g4splat.planes.ransac_fit import Plane

W, H = 80, 60
UP = np.array([0.0, 0.0, 1.0])


def plane(normal, point) -> Plane:
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    p = np.asarray(point, float)
    return Plane(normal=n, offset=float(n @ p), centroid=p)


WALL = plane([-1, 0, 0], [3.0, 0, 1])  # x = 3, facing the cameras
FLOOR = plane([0, 0, 1], [1.5, 0, 0])  # z = 0


def camera(y: float, name: str) -> Camera:
    K = intrinsics_from_fov(W, H, 70.0)
    K[0, 2] += 3.0  # off-centre principal point
    eye = np.array([0.0, y, 1.2])
    return Camera(K, W, H, look_at(eye, eye + np.array([1.0, 0.0, -0.45]), UP), name=name)


def render(cam: Camera, planes: list[Plane]) -> tuple[np.ndarray, np.ndarray]:
    """(z-depth [H, W], label of the nearest plane [H, W]) of a scene made of `planes`."""
    z = np.stack([ray_plane_depth(p, cam.K, cam.world_to_camera, W, H, min_ray_cosine=0.01) for p in planes])
    z = np.where(np.isnan(z), np.inf, z)
    labels = np.argmin(z, axis=0).astype(np.int16)
    depth = z.min(axis=0)
    labels[~np.isfinite(depth)] = -1
    return np.where(np.isfinite(depth), depth, np.nan).astype(np.float32), labels


def scene_points(cams, depths, stride=2):
    return np.concatenate([c.unproject_depth(np.nan_to_num(d.astype(np.float64)))[::stride, ::stride].reshape(-1, 3)[
        np.isfinite(d[::stride, ::stride]).ravel()] for c, d in zip(cams, depths)])  # fmt: skip


def two_view_scene(planes):
    cams = [camera(-0.3, "a.png"), camera(0.3, "b.png")]
    rendered = [render(c, planes) for c in cams]
    depths = [r[0] for r in rendered]
    points = scene_points(cams, depths)
    local = []
    for cam, (depth, labels) in zip(cams, rendered):
        local += view_local_planes(cam.name, cam, depth, labels, points, depth_tolerance=0.01)
    return cams, rendered, points, local


def test_association_keeps_points_on_the_surface_and_drops_occluded_ones():
    cam = camera(0.0, "a.png")
    depth, labels = render(cam, [WALL])
    on_wall = cam.unproject_depth(depth.astype(np.float64)).reshape(-1, 3)[::7]
    behind = on_wall + np.array([0.5, 0.0, 0.0])  # hidden behind the wall
    in_front = on_wall - np.array([0.5, 0.0, 0.0])  # floating in front
    points = np.concatenate([on_wall, behind, in_front])
    (ids,) = associate_points(points, cam, depth, labels, depth_tolerance=0.01)
    assert set(ids.tolist()) == set(range(len(on_wall)))


def test_two_coplanar_fragments_seen_from_two_views_merge_and_perpendicular_planes_do_not():
    cams, rendered, points, local = two_view_scene([WALL, FLOOR])
    assert len(local) == 4, "each view sees a wall fragment and a floor fragment"
    result = merge_planes(local, points, MergeConfig())
    assert len(result.planes) == 2
    by_normal = {tuple(np.round(p.plane.normal).astype(int)): p for p in result.planes}
    wall, floor = by_normal[(-1, 0, 0)], by_normal[(0, 0, 1)]
    assert wall.views == ("a.png", "b.png") and floor.views == ("a.png", "b.png")
    assert abs(wall.plane.offset - WALL.offset) < 1e-3 and abs(floor.plane.offset - FLOOR.offset) < 1e-3
    # The union holds the points of both views.
    assert len(wall.point_ids) > max(len(lp.point_ids) for lp in local if lp.ref in wall.members)


def test_perpendicular_planes_sharing_points_do_not_merge_but_the_overlap_rule_alone_would():
    shared = np.arange(100)
    a = LocalPlane(PlaneRef("a.png", 0), shared, WALL)
    b = LocalPlane(PlaneRef("b.png", 0), shared, FLOOR)
    assert overlap(a.point_ids, b.point_ids) == 1.0
    assert not can_merge(a.plane, a.point_ids, b.plane, b.point_ids, MergeConfig(), max_offset=0.05)
    assert len(merge_planes([a, b], np.zeros((100, 3)), MergeConfig()).planes) == 2


def test_parallel_walls_one_metre_apart_do_not_merge():
    near = plane([-1, 0, 0], [3.0, 0.0, 1.0])
    far = plane([-1, 0, 0], [4.0, 0.0, 1.0])
    shared = np.arange(50)
    assert not can_merge(near, shared, far, shared, MergeConfig(), max_offset=0.05)
    # Two views: one sees the near wall, the other (as if a door opened) the far one behind it.
    cam_a, cam_b = camera(-0.3, "a.png"), camera(0.3, "b.png")
    (da, la), (db, lb) = render(cam_a, [near]), render(cam_b, [far])
    points = scene_points([cam_a, cam_b], [da, db])
    local = view_local_planes("a.png", cam_a, da, la, points, depth_tolerance=0.01)
    local += view_local_planes("b.png", cam_b, db, lb, points, depth_tolerance=0.01)
    assert len(merge_planes(local, points, MergeConfig()).planes) == 2


def test_coplanar_planes_without_shared_points_stay_apart():
    a = LocalPlane(PlaneRef("a.png", 0), np.arange(0, 100), WALL)
    b = LocalPlane(PlaneRef("b.png", 0), np.arange(100, 200), WALL)
    assert len(merge_planes([a, b], np.zeros((200, 3)), MergeConfig()).planes) == 2


def test_ids_persist_when_views_are_added(tmp_path):
    cams, rendered, points, local = two_view_scene([WALL, FLOOR])
    first = [lp for lp in local if lp.ref.view == "a.png"]
    before = merge_planes(first, points, MergeConfig())
    assert [p.id for p in before.planes] == [0, 1] and before.next_id == 2
    path = before.save(tmp_path / "global_planes.json")
    saved = SavedMembership.load(path)
    assert saved.next_id == 2 and saved.members == {p.id: p.members for p in before.planes}
    after = merge_planes(local, points, MergeConfig(), previous=saved)
    assert [p.id for p in after.planes] == [0, 1], "view b joins the existing planes"
    for p in after.planes:
        old = next(q for q in before.planes if q.id == p.id)
        assert set(old.members) < set(p.members)
    # A third view sees a new surface: it gets a new id, never a reused one.
    ceiling = plane([0, 0, -1], [1.5, 0, 2.6])
    cam_c = Camera(cams[0].K, W, H, look_at(np.array([1.0, 0, 1.2]), np.array([1.6, 0.0, 2.6]), np.array([1.0, 0, 0])), name="c.png")
    dc, lc = render(cam_c, [ceiling])
    more_points = np.concatenate([points, scene_points([cam_c], [dc])])
    third = local + view_local_planes("c.png", cam_c, dc, lc, more_points, depth_tolerance=0.01)
    grown = merge_planes(third, more_points, MergeConfig(), previous=SavedMembership.load(after.save(path)))
    assert [p.id for p in grown.planes] == [0, 1, 2] and grown.next_id == 3
    assert grown.planes[2].views == ("c.png",)


def test_offset_tolerance_scales_with_the_scene_unit():
    near = plane([-1, 0, 0], [3.0, 0, 1])
    off = plane([-1, 0, 0], [3.3, 0, 1])  # 30 cm, or 3 cm in a scene whose unit is 10 cm
    ids = np.arange(10)
    a, b = LocalPlane(PlaneRef("a", 0), ids, near), LocalPlane(PlaneRef("b", 0), ids, off)
    assert len(merge_planes([a, b], np.zeros((10, 3)), MergeConfig()).planes) == 2
    assert len(merge_planes([a, b], np.zeros((10, 3)), MergeConfig(), unit_scale=10.0).planes) == 1


@pytest.mark.parametrize("angle, merges", [(10.0, True), (30.0, False)])
def test_normal_angle_threshold(angle, merges):
    t = np.radians(angle)
    tilted = plane([-np.cos(t), np.sin(t), 0], [3.0, 0, 1])
    ids = np.arange(10)
    result: GlobalPlanes = merge_planes(
        [LocalPlane(PlaneRef("a", 0), ids, WALL), LocalPlane(PlaneRef("b", 0), ids, tilted)], np.zeros((10, 3)), MergeConfig()
    )
    assert (len(result.planes) == 1) is merges
