from __future__ import annotations

import numpy as np
import pytest
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at
from g4splat_shared.scene_io import SparsePoints, Split

from g4splat.core.errors import UserError
from g4splat.poses.view_selection import points_seen_by, training_split


def walk(count: int, rng) -> dict[str, Camera]:
    """A walk through three spots of a room, `count` frames, each spot looking its own way."""
    spots = [((0.0, 0.0, 1.5), 0.0), ((4.0, 0.0, 1.5), 2.0), ((2.0, 3.0, 1.5), 4.0)]
    K = intrinsics_from_fov(64, 48, 60.0)
    cams = {}
    for i in range(count):
        centre, yaw = spots[i * len(spots) // count]
        eye = np.add(centre, rng.normal(0, 0.02, 3))
        target = eye + [np.cos(yaw), np.sin(yaw), 0.0]
        cams[f"frame_{i:03d}.jpg"] = Camera(K, 64, 48, look_at(eye, target, [0, 0, 1]), name=f"frame_{i:03d}.jpg")
    return cams


def spot_of(name: str, count: int) -> int:
    return int(name[6:9]) * 3 // count


def test_views_n_spreads_over_the_registered_images_in_capture_order():
    cams = walk(15, np.random.default_rng(0))
    names = list(cams)
    unregistered = names[4]
    del cams[unregistered]
    split = training_split(names, cams, 3)
    assert split.test == [] and len(split.train) == 3
    assert sorted(spot_of(n, 15) for n in split.train) == [0, 1, 2], "one view per spot"
    assert split.train == sorted(split.train, key=names.index)
    everything = training_split(names, cams, None)
    assert everything.train == [n for n in names if n != unregistered] and everything.test == []
    with pytest.raises(UserError, match="14 registered") as err:
        training_split(names, cams, 15)
    assert err.value.code == "too_few_views"


def test_an_input_split_keeps_its_test_views_out_of_training():
    cams = walk(12, np.random.default_rng(1))
    names = list(cams)
    given = Split(train=names[:8], test=names[8:] + ["never_registered.jpg"])
    split = training_split(names, cams, 2, given)
    assert split.test == names[8:]
    assert len(split.train) == 2 and set(split.train) <= set(names[:8])
    assert training_split(names, cams, None, Split(train=[], test=names[:2])).train == names[2:]


def test_points_seen_by_keeps_points_the_training_views_support():
    points = SparsePoints(
        xyz=np.arange(15.0).reshape(5, 3), rgb=np.zeros((5, 3)), error=np.zeros(5), ids=[1, 2, 3, 4, 5]
    )
    observations = {"a": np.array([1, 2, 3]), "b": np.array([1, 2, 4]), "c": np.array([3, 4, 5]), "d": np.array([5])}
    keypoints = {n: np.c_[ids, ids].astype(float) for n, ids in observations.items()}
    kept = points_seen_by(points, observations, keypoints, ["a", "b"])
    np.testing.assert_array_equal(kept.points.ids, [1, 2])
    np.testing.assert_array_equal(kept.points.xyz, points.xyz[:2])
    np.testing.assert_array_equal(kept.observations["a"], [1, 2])
    np.testing.assert_array_equal(kept.observations["c"], [])
    np.testing.assert_array_equal(kept.keypoints["b"], [[1, 1], [2, 2]])
    loose = points_seen_by(points, observations, keypoints, ["a", "c"], min_views=1)
    np.testing.assert_array_equal(loose.points.ids, [1, 2, 3, 4, 5])
