"""Candidate selection on analytic views of a flat wall (the plane z = 3, cameras at z = 0 looking +z)."""

from __future__ import annotations

import numpy as np
import pytest
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at

from g4splat.generative.config import GenerativeConfig
from g4splat.generative.view_selection import Candidate, covisibility, invisible_fraction, select_views

W, H = 64, 48
WALL = 3.0


def _camera(x: float, fov: float = 60.0) -> Camera:
    eye = np.array([x, 0.0, 0.0])
    w2c = look_at(eye, eye + [0.0, 0.0, 1.0], np.array([0.0, -1.0, 0.0]))
    return Camera(K=intrinsics_from_fov(W, H, fov), width=W, height=H, world_to_camera=w2c)


def _candidate(x: float = 0.0, unseen_columns: int = 0, fov: float = 60.0) -> Candidate:
    """A view of the wall whose leftmost `unseen_columns` columns are unseen."""
    seen = np.ones((H, W), dtype=bool)
    seen[:, :unseen_columns] = False
    return Candidate(camera=_camera(x, fov), depth=np.full((H, W), WALL), seen=seen)


def _wall_half_width(fov: float = 60.0) -> float:
    return WALL * np.tan(np.radians(fov) / 2.0)


def test_invisible_fraction_counts_every_pixel_of_the_image():
    c = _candidate(unseen_columns=16)
    assert invisible_fraction(c) == pytest.approx(0.25)
    # Pixels where nothing rendered (no depth) are unseen too: a view showing nothing is not
    # a view with nothing to inpaint.
    depth = c.depth.copy()
    depth[:, 16:32] = np.nan
    seen = c.seen & np.isfinite(depth)
    assert invisible_fraction(Candidate(c.camera, depth, seen)) == pytest.approx(0.5)
    assert invisible_fraction(Candidate(c.camera, np.zeros((H, W)), np.zeros((H, W), bool))) == 1.0


def test_covisibility_of_shifted_and_occluded_views():
    a = _candidate()
    assert covisibility(a, a) == pytest.approx(1.0)
    shifted = _candidate(x=_wall_half_width())  # half the wall's visible width to the right
    assert covisibility(a, shifted) == pytest.approx(0.5, abs=0.03)
    apart = _candidate(x=3.0 * _wall_half_width())
    assert covisibility(a, apart) == 0.0
    occluded = Candidate(a.camera, np.full((H, W), 1.0), a.seen)  # something stands in front of the wall
    assert covisibility(a, occluded) == 0.0
    # A narrow view inside a wide one is fully covered by it, not the other way round.
    narrow, wide = _candidate(fov=30.0), _candidate(fov=90.0)
    assert covisibility(narrow, wide) == pytest.approx(1.0)
    assert covisibility(wide, narrow) < 0.5


def test_views_with_too_few_or_too_many_unseen_pixels_are_dropped():
    config = GenerativeConfig(min_invisible=0.05, max_invisible=0.6)
    few = _candidate(unseen_columns=1)  # 1.6 % unseen
    many = _candidate(x=10.0, unseen_columns=48)  # 75 % unseen
    good = _candidate(x=20.0, unseen_columns=16)  # 25 % unseen
    assert select_views([few, many, good], config, seed=0) == [2]


def test_a_fully_seen_view_is_never_inpainted():
    config = GenerativeConfig(min_invisible=0.0, max_invisible=1.0)
    seen = _candidate()
    one_column = _candidate(x=10.0, unseen_columns=1)
    assert invisible_fraction(seen) == 0.0
    assert select_views([seen, one_column], config, seed=0) == [1]


def test_identical_views_keep_only_the_first():
    config = GenerativeConfig()
    a = _candidate(unseen_columns=16)
    b = _candidate(unseen_columns=16)
    other = _candidate(x=10.0, unseen_columns=16)
    assert select_views([a, b, other], config, seed=0) == [0, 2]


def test_partly_overlapping_views_are_kept():
    a = _candidate(unseen_columns=16)
    shifted = _candidate(x=_wall_half_width(), unseen_columns=16)
    assert select_views([a, shifted], GenerativeConfig(max_covisibility=0.9), seed=0) == [0, 1]
    assert select_views([a, shifted], GenerativeConfig(max_covisibility=0.4), seed=0) == [0]


def test_at_most_views_per_loop():
    views = [_candidate(x=10.0 * i, unseen_columns=16) for i in range(5)]
    assert select_views(views, GenerativeConfig(views_per_loop=3), seed=0) == [0, 1, 2]
    assert select_views(views, GenerativeConfig(views_per_loop=10), seed=1) == [0, 1, 2, 3, 4]


def test_candidates_past_the_last_view_kept_are_never_asked_for():
    """The loop renders candidates on demand: selection must stop reading once it has its
    views, and keep what it would keep from the whole list."""
    seen, a, a_again, b, c, d = (_candidate(), _candidate(unseen_columns=16), _candidate(unseen_columns=16),
                                 *(_candidate(x=10.0 * i, unseen_columns=16) for i in (1, 2, 3)))  # fmt: skip
    views = [seen, a, a_again, b, c, d]
    asked: list[int] = []

    def on_demand():
        for i, view in enumerate(views):
            asked.append(i)
            yield view

    config = GenerativeConfig(views_per_loop=3)
    assert select_views(on_demand(), config, seed=0) == select_views(views, config, seed=0) == [1, 3, 4]
    assert asked == [0, 1, 2, 3, 4]


def test_candidate_checks_shapes():
    with pytest.raises(ValueError):
        Candidate(_camera(0.0), np.ones((H, W + 1)), np.ones((H, W), dtype=bool))
