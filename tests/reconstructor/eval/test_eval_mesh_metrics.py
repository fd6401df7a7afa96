from __future__ import annotations

import math

import numpy as np
import pytest

from g4splat.eval.config import EvalConfig, MeshProtocol
from g4splat.eval.mesh_metrics import (
    distance_metrics,
    nearest_neighbours,
    nearest_neighbours_brute_force,
    normal_metrics,
)
from g4splat.eval.mesh_protocol import evaluate_mesh_pair
from g4splat.eval.mesh_sampling import SurfaceMesh, sample_surface, triangle_areas, voxel_downsample

SMALL = EvalConfig(normal_samples=20_000, samples=20_000)
PROTOCOLS = MeshProtocol.BOTH.members()


def grid_plane(size_m: float = 1.0, cells: int = 100) -> SurfaceMesh:
    """A z = 0 square of side `size_m` centred on the origin, `cells` x `cells` quads."""
    ticks = np.linspace(-size_m / 2, size_m / 2, cells + 1)
    xs, ys = np.meshgrid(ticks, ticks, indexing="ij")
    vertices = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)
    idx = np.arange((cells + 1) ** 2).reshape(cells + 1, cells + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    triangles = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return SurfaceMesh(vertices=vertices, triangles=triangles)


def moved(
    mesh: SurfaceMesh, rotation: np.ndarray | None = None, shift=(0.0, 0.0, 0.0)
) -> SurfaceMesh:
    rotation = np.eye(3) if rotation is None else rotation
    return SurfaceMesh(mesh.vertices @ rotation.T + np.asarray(shift), mesh.triangles)


def rotation_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


@pytest.mark.parametrize("protocol", PROTOCOLS)
def test_identical_meshes_score_perfectly(protocol):
    plane = grid_plane()
    result = evaluate_mesh_pair(plane, plane, protocol, SMALL, seed=3)
    assert result.distances.chamfer_cm == pytest.approx(0.0, abs=1e-9)
    assert result.distances.fscore_pct == pytest.approx(100.0)
    assert result.normals.normal_consistency == pytest.approx(1.0)


@pytest.mark.parametrize("protocol", PROTOCOLS)
def test_copy_shifted_by_3cm_has_chamfer_3cm_and_full_fscore(protocol):
    plane = grid_plane()
    result = evaluate_mesh_pair(plane, moved(plane, shift=(0, 0, 0.03)), protocol, SMALL, seed=1)
    assert result.distances.accuracy_cm == pytest.approx(3.0, abs=0.05)
    assert result.distances.completeness_cm == pytest.approx(3.0, abs=0.05)
    assert result.distances.chamfer_cm == pytest.approx(3.0, abs=0.05)
    assert result.distances.fscore_pct == pytest.approx(100.0)
    assert result.normals.normal_consistency == pytest.approx(1.0)


@pytest.mark.parametrize("protocol", PROTOCOLS)
def test_copy_shifted_by_10cm_has_zero_fscore(protocol):
    plane = grid_plane()
    result = evaluate_mesh_pair(plane, moved(plane, shift=(0, 0, 0.10)), protocol, SMALL, seed=1)
    assert result.distances.chamfer_cm == pytest.approx(10.0, abs=0.1)
    assert result.distances.precision_pct == 0.0
    assert result.distances.recall_pct == 0.0
    assert result.distances.fscore_pct == 0.0


@pytest.mark.parametrize("protocol", PROTOCOLS)
@pytest.mark.parametrize("degrees", [20.0, 45.0, 70.0])
def test_tilted_plane_normal_consistency_is_cos_of_tilt(protocol, degrees):
    plane = grid_plane()
    tilted = moved(plane, rotation_x(math.radians(degrees)))
    result = evaluate_mesh_pair(tilted, plane, protocol, SMALL, seed=0)
    expected = math.cos(math.radians(degrees))
    assert result.normals.normal_accuracy == pytest.approx(expected, abs=1e-6)
    assert result.normals.normal_completeness == pytest.approx(expected, abs=1e-6)
    assert result.normals.normal_consistency == pytest.approx(expected, abs=1e-6)


def test_near_normals_score_the_shape_where_the_surface_is_right():
    ticks = np.linspace(0.0, 1.0, 30)
    xs, ys = np.meshgrid(ticks, ticks)
    wall = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)
    up = np.tile([0.0, 0.0, 1.0], (len(wall), 1))
    tilt = math.radians(60.0)
    crumpled = np.tile([0.0, math.sin(tilt), math.cos(tilt)], (len(wall), 1))
    # The right wall, crumpled (its normals 60 degrees off), plus a flat piece 1 m away.
    pred = np.concatenate([wall + [0.0, 0.0, 0.01], wall + [0.0, 0.0, 1.0]])
    pred_normals = np.concatenate([crumpled, up])
    result = normal_metrics(pred, pred_normals, wall, up, threshold_m=0.05)
    assert result.normal_accuracy == pytest.approx(0.5 * (0.5 + 1.0))
    assert result.normal_accuracy_near == pytest.approx(0.5), "only the points near the wall count"
    assert result.normal_completeness_near == pytest.approx(0.5)
    assert normal_metrics(pred, pred_normals, wall, up).normal_accuracy_near is None


@pytest.mark.parametrize("protocol", PROTOCOLS)
def test_near_normals_are_absent_when_no_point_is_near(protocol):
    plane = grid_plane()
    far = evaluate_mesh_pair(plane, moved(plane, shift=(0, 0, 0.10)), protocol, SMALL, seed=1)
    assert far.normals.normal_accuracy_near is None and far.normals.normal_completeness_near is None
    tilted = evaluate_mesh_pair(moved(plane, rotation_x(math.radians(45.0))), plane, protocol, SMALL, seed=0)
    assert tilted.normals.normal_accuracy_near == pytest.approx(math.cos(math.radians(45.0)), abs=1e-6)


def test_normals_ignore_orientation():
    rng = np.random.default_rng(0)
    points = rng.uniform(-1, 1, (500, 3))
    normals = rng.normal(size=(500, 3))
    result = normal_metrics(points, normals, points, -3.0 * normals)
    assert result.normal_consistency == pytest.approx(1.0)


def test_fscore_counts_points_within_threshold():
    gt = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    # Two predicted points 1 cm off, two 20 cm off: precision 50 %; only gt 0 and 1 are matched.
    pred = gt[:2] + [0.0, 0.01, 0.0]
    pred = np.concatenate([pred, [[5.0, 0.2, 0.0], [6.0, 0.2, 0.0]]])
    result = distance_metrics(pred, gt, threshold_m=0.05)
    assert result.precision_pct == pytest.approx(50.0)
    recall = 2 / 4
    assert result.recall_pct == pytest.approx(100.0 * recall)
    assert result.fscore_pct == pytest.approx(100.0 * 2 * 0.5 * recall / (0.5 + recall))


def test_kdtree_matches_brute_force():
    rng = np.random.default_rng(7)
    query, reference = rng.normal(size=(3000, 3)), rng.normal(size=(2000, 3))
    fast = nearest_neighbours(query, reference)
    slow = nearest_neighbours_brute_force(query, reference)
    np.testing.assert_allclose(fast.distance, slow.distance, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(fast.index, slow.index)


def test_samples_are_seeded_area_uniform_and_on_the_surface():
    plane = grid_plane()
    a = sample_surface(plane, 40_000, seed=5)
    b = sample_surface(plane, 40_000, seed=5)
    c = sample_surface(plane, 40_000, seed=6)
    np.testing.assert_array_equal(a.points, b.points)
    assert not np.array_equal(a.points, c.points)
    assert np.all(np.abs(a.points[:, 2]) < 1e-12)
    np.testing.assert_allclose(np.abs(a.normals[:, 2]), 1.0)
    # Area-uniform on the unit square: each quadrant holds a quarter of the samples.
    quadrant = (a.points[:, 0] > 0).astype(int) * 2 + (a.points[:, 1] > 0)
    counts = np.bincount(quadrant, minlength=4) / len(a.points)
    np.testing.assert_allclose(counts, 0.25, atol=0.01)


def test_voxel_downsample_keeps_one_point_per_voxel():
    plane = grid_plane(cells=100)
    down = voxel_downsample(plane.vertices, 0.02)
    assert 2500 <= len(down) <= 2601
    assert np.all(np.abs(down[:, 2]) < 1e-12)


def test_triangle_areas_sum_to_plane_area():
    assert triangle_areas(grid_plane(size_m=2.0, cells=10)).sum() == pytest.approx(4.0)


def test_both_is_not_a_single_protocol():
    plane = grid_plane(cells=4)
    with pytest.raises(ValueError, match="one protocol"):
        evaluate_mesh_pair(plane, plane, MeshProtocol.BOTH, SMALL)


def test_empty_points_are_rejected():
    with pytest.raises(ValueError, match="empty"):
        distance_metrics(np.zeros((0, 3)), np.zeros((4, 3)))


def joined(*meshes: SurfaceMesh) -> SurfaceMesh:
    vertices, triangles, offset = [], [], 0
    for mesh in meshes:
        vertices.append(mesh.vertices)
        triangles.append(mesh.triangles + offset)
        offset += len(mesh.vertices)
    return SurfaceMesh(np.concatenate(vertices), np.concatenate(triangles))


def test_area_outside_the_room_is_the_share_beyond_the_true_bounding_box():
    floor = moved(grid_plane(1.0, 20), shift=(0.0, 0.0, 0.0))
    ceiling = moved(grid_plane(1.0, 20), shift=(0.0, 0.0, 1.0))
    room = joined(floor, ceiling)
    # A quarter-area square 30 cm above the ceiling (a surface fused behind it), and one 3 cm
    # above it (within the 5 cm margin).
    behind = moved(grid_plane(0.5, 10), shift=(0.0, 0.0, 1.3))
    close = moved(grid_plane(0.5, 10), shift=(0.0, 0.0, 1.03))
    pred = joined(floor, ceiling, behind, close)
    result = evaluate_mesh_pair(pred, room, MeshProtocol.SAMPLES, SMALL, seed=0)
    assert result.area_outside_room_pct == pytest.approx(100.0 * 0.25 / 2.5)
    inside = evaluate_mesh_pair(room, room, MeshProtocol.REFERENCE, SMALL, seed=0)
    assert inside.area_outside_room_pct == 0.0
    strict = evaluate_mesh_pair(pred, room, MeshProtocol.SAMPLES, EvalConfig(samples=20_000, room_margin_m=0.0), seed=0)
    assert strict.area_outside_room_pct == pytest.approx(100.0 * 0.5 / 2.5)
