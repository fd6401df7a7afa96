from __future__ import annotations

import numpy as np
import pytest

from g4splat.synth.geometry import (
    box,
    box_between,
    concatenate,
    cylinder,
    ellipsoid,
    quad,
    rotation_z,
)


def _outward_share(part, centre) -> float:
    centroids = part.vertices[part.triangles].mean(axis=1)
    return float(np.mean(np.einsum("ij,ij->i", part.face_normals(), centroids - centre) > 0))


@pytest.mark.parametrize(
    "part, centre",
    [
        (box((1.0, 2.0, 0.5), (0.3, -0.2, 1.0), 0), (0.3, -0.2, 1.0)),
        (cylinder(0.4, 1.2, (0.0, 0.0, 0.0), 0), (0.0, 0.0, 0.6)),
        (cylinder(0.4, 1.2, (1.0, 2.0, 0.0), 0, top_radius=0.2), (1.0, 2.0, 0.6)),
        (ellipsoid((0.5, 0.3, 0.2), (0.0, 1.0, 2.0), 0), (0.0, 1.0, 2.0)),
    ],
)
def test_closed_primitives_face_outwards_and_shading_normals_agree(part, centre):
    assert _outward_share(part, np.asarray(centre)) == 1.0
    agreement = np.einsum("tcj,tj->tc", part.corner_normals, part.face_normals())
    assert agreement.min() > 0.8
    assert np.allclose(np.linalg.norm(part.corner_normals, axis=2), 1.0)


def test_quad_surface_coordinates_are_metres_along_its_edges():
    part = quad([1.0, 0.0, 0.0], [0.0, 3.0, 0.0], [0.0, 0.0, 2.0], material=4, uv_origin=(5.0, 1.0))
    rng = np.random.default_rng(0)
    for t in range(part.triangle_count):
        w = rng.dirichlet(np.ones(3))
        point = w @ part.vertices[part.triangles[t]]
        uv = w @ part.corner_uv[t]
        assert uv == pytest.approx([5.0 + point[1], 1.0 + point[2]])
    assert set(part.material) == {4}


def test_box_faces_tile_the_surface_area():
    size = np.array([0.4, 1.5, 0.7])
    part = box(size, (0.0, 0.0, 0.0), 0)
    tri = part.vertices[part.triangles]
    area = (
        0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    )
    expected = 2 * (size[0] * size[1] + size[1] * size[2] + size[0] * size[2])
    assert area == pytest.approx(expected)
    uv_area = (
        0.5
        * np.abs(
            np.cross(
                part.corner_uv[:, 1] - part.corner_uv[:, 0],
                part.corner_uv[:, 2] - part.corner_uv[:, 0],
            )
        ).sum()
    )
    assert uv_area == pytest.approx(expected)


def test_box_between_spans_its_corners():
    part = box_between([-1.0, 0.5, 0.0], [2.0, 0.75, 3.0], 1)
    assert part.vertices.min(axis=0) == pytest.approx([-1.0, 0.5, 0.0])
    assert part.vertices.max(axis=0) == pytest.approx([2.0, 0.75, 3.0])


def test_transform_moves_points_and_normals_but_not_surface_coordinates():
    part = cylinder(0.3, 1.0, (0.0, 0.0, 0.0), 2)
    rotation = rotation_z(0.7)
    moved = part.transformed(rotation, [1.0, -2.0, 0.5])
    assert moved.vertices == pytest.approx(part.vertices @ rotation.T + [1.0, -2.0, 0.5])
    assert moved.corner_normals == pytest.approx(part.corner_normals @ rotation.T)
    assert np.array_equal(moved.corner_uv, part.corner_uv)


def test_concatenate_offsets_vertex_indices():
    a = box((1, 1, 1), (0, 0, 0), 0)
    b = box((1, 1, 1), (5, 0, 0), 1)
    both = concatenate([a, b])
    assert both.triangle_count == a.triangle_count + b.triangle_count
    second = both.vertices[both.triangles[a.triangle_count :]]
    assert second[..., 0].min() == pytest.approx(4.5)
    assert list(both.material) == [0] * a.triangle_count + [1] * b.triangle_count


def test_long_thin_quads_are_cut_into_stout_pieces():
    part = quad([0.0, 0.0, 0.0], [6.0, 0.0, 0.0], [0.0, 0.015, 0.0], material=0)
    tri = part.vertices[part.triangles]
    edges = np.linalg.norm(np.roll(tri, -1, axis=1) - tri, axis=2)
    assert edges.max(axis=1).max() / 0.015 < 12.0
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    assert area.sum() == pytest.approx(6.0 * 0.015)
    assert np.all(part.face_normals() == pytest.approx(np.tile([0.0, 0.0, 1.0], (len(tri), 1))))
    assert part.corner_uv[..., 0] == pytest.approx(tri[..., 0])
