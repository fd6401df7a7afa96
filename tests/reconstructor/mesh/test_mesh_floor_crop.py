"""What lies under a measured floor is cut from the mesh; an assumed floor cuts nothing."""

from __future__ import annotations

import numpy as np
import pytest

from g4splat.mesh.clean import crop_below
from g4splat.mesh.stage import under_floor_cropped
from g4splat.mesh.types import TriangleMesh
from g4splat.planes.room_file import RoomHeightsFile, load_room, save_room


def square(z: float, size: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    vertices = np.array([[0, 0, z], [size, 0, z], [size, size, z], [0, size, z]], dtype=np.float64)
    return vertices, np.array([[0, 1, 2], [0, 2, 3]])


def two_floors(sunk_by: float) -> TriangleMesh:
    """The floor at z = 0 (1 m^2) and a copy `sunk_by` under it (1 m^2)."""
    (va, ta), (vb, tb) = square(0.0), square(-sunk_by)
    vertices = np.concatenate([va, vb])
    triangles = np.concatenate([ta, tb + 4])
    return TriangleMesh(vertices, triangles, np.full((8, 3), 0.5), np.tile([0.0, 0.0, 1.0], (8, 1)))


def room(floor: float | None, floor_from: str, unit_scale: float = 1.0) -> RoomHeightsFile:
    return RoomHeightsFile(np.array([0.0, 0.0, 1.0]), floor, 2.5, floor_from, unit_scale)


def test_crop_below_keeps_the_triangles_above_the_height():
    mesh = two_floors(0.5)
    kept = crop_below(mesh, np.array([0.0, 0.0, 1.0]), -0.2)
    assert kept.num_triangles == 2 and kept.num_vertices == 4
    np.testing.assert_array_equal(kept.vertices[:, 2], 0.0)
    assert kept.area() == pytest.approx(1.0)


def test_a_measured_floor_crops_what_lies_beyond_the_margin_under_it():
    mesh, crop = under_floor_cropped(two_floors(0.5), room(0.05, "measured floor pixels"), 0.15)
    assert mesh.num_triangles == 2
    assert crop["height"] == pytest.approx(-0.10)
    assert crop["removed_triangles"] == 2 and crop["removed_area_pct"] == pytest.approx(50.0)
    within, crop = under_floor_cropped(two_floors(0.08), room(0.05, "global planes"), 0.15)
    assert within.num_triangles == 4 and crop["removed_triangles"] == 0, "8 cm under the true floor: within the margin"


def test_the_margin_is_in_metres():
    _, crop = under_floor_cropped(two_floors(0.5), room(0.0, "global planes", unit_scale=2.0), 0.15)
    assert crop["height"] == pytest.approx(-0.30)


@pytest.mark.parametrize(
    ("found", "margin"),
    [(None, 0.15), (room(0.0, "camera heights"), 0.15), (room(None, "global planes"), 0.15), (room(0.0, "global planes"), None)],
)
def test_nothing_is_cropped_without_a_measured_floor_or_a_margin(found, margin):
    mesh, crop = under_floor_cropped(two_floors(0.5), found, margin)
    assert crop is None and mesh.num_triangles == 4


def test_room_file_round_trip(tmp_path):
    assert load_room(tmp_path) is None
    save_room(tmp_path, room(0.07, "measured floor pixels", unit_scale=1.5))
    loaded = load_room(tmp_path)
    assert loaded.floor == 0.07 and loaded.ceiling == 2.5 and loaded.unit_scale == 1.5 and loaded.floor_measured
    np.testing.assert_array_equal(loaded.up, [0.0, 0.0, 1.0])
