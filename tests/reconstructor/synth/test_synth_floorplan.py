from __future__ import annotations

import numpy as np
import pytest

from g4splat.synth.floorplan import Rect, Wall, walkable_map
from g4splat.synth.room import wall_rectangles


def test_wall_frame_puts_the_room_on_the_left():
    wall = Wall((4.0, 0.0), (0.0, 1.0), 3.0)
    assert wall.inward == pytest.approx([-1.0, 0.0])
    rotation, translation = wall.frame(1.0, offset=0.1)
    assert np.linalg.det(rotation) == pytest.approx(1.0)
    assert rotation @ [0.0, 1.0, 0.0] == pytest.approx([-1.0, 0.0, 0.0])
    assert translation == pytest.approx([3.9, 1.0, 0.0])


def test_walkable_map_keeps_its_margins_and_the_largest_region():
    room = Rect(0.0, 0.0, 6.0, 4.0)
    wall = Rect(2.9, 0.0, 3.1, 4.0)
    small_side = Rect(0.0, 0.0, 0.5, 4.0)
    walkable = walkable_map(room, [wall, small_side], wall_margin=0.5, obstacle_margin=0.3)
    cells = walkable.cells()
    assert cells[:, 0].min() > 3.4 - 0.05
    assert cells[:, 0].max() < 5.5 + 0.05
    assert cells[:, 1].min() > 0.5 - 0.05
    assert walkable.area == pytest.approx(2.1 * 3.0, rel=0.1)
    assert walkable.walkable(np.array([[4.5, 2.0], [1.5, 2.0], [10.0, 2.0]])).tolist() == [
        True,
        False,
        False,
    ]
    centre_clearance = walkable.clearance_at(np.array([[4.45, 2.0]]))[0]
    assert centre_clearance == pytest.approx(1.05, abs=0.1)


def test_rect_relations():
    a = Rect(0, 0, 2, 2)
    assert a.overlaps(Rect(1, 1, 3, 3)) and not a.overlaps(Rect(2, 0, 3, 1))
    assert a.contains(Rect(0.5, 0.5, 2.0, 1.0)) and not a.contains(Rect(-0.1, 0, 1, 1))
    assert Rect.around(np.array([[1, 5], [-1, 2]])) == Rect(-1, 2, 1, 5)


def test_wall_rectangles_tile_the_wall_around_openings():
    rects = wall_rectangles(5.0, 2.6, [(1.0, 2.0, 2.1), (3.0, 3.5, 2.6)])
    area = sum((b - a) * (z1 - z0) for a, b, z0, z1 in rects)
    assert area == pytest.approx(5.0 * 2.6 - 1.0 * 2.1 - 0.5 * 2.6)
    for a, b, z0, _ in rects:
        mid = (a + b) / 2
        assert not (1.0 < mid < 2.0 and z0 < 2.1)
        assert not (3.0 < mid < 3.5)
