from __future__ import annotations

import itertools

import numpy as np
import pytest

from g4splat.synth.camera_path import PathPlan, smooth_yaw_track, wander, waypoint_walk
from g4splat.synth.floorplan import Rect, walkable_map


def _brute_force_track(score: np.ndarray, max_step: int, penalty: float) -> float:
    views, bins = score.shape
    best = -np.inf
    for track in itertools.product(range(bins), repeat=views):
        steps = [((b - a + bins // 2) % bins) - bins // 2 for a, b in itertools.pairwise(track)]
        if any(abs(s) > max_step for s in steps):
            continue
        total = sum(score[v, b] for v, b in enumerate(track)) - penalty * sum(abs(s) for s in steps)
        best = max(best, total)
    return best


def _track_value(score, track, penalty):
    bins = score.shape[1]
    steps = [((b - a + bins // 2) % bins) - bins // 2 for a, b in itertools.pairwise(track)]
    return score[np.arange(len(track)), track].sum() - penalty * sum(abs(s) for s in steps), steps


@pytest.mark.parametrize("seed", range(5))
def test_yaw_track_is_the_best_slowly_turning_sequence(seed):
    score = np.random.default_rng(seed).random((5, 8))
    track = smooth_yaw_track(score, max_step_bins=1, step_penalty=0.05)
    value, steps = _track_value(score, track, 0.05)
    assert max(abs(s) for s in steps) <= 1
    assert value == pytest.approx(_brute_force_track(score, 1, 0.05))


def test_yaw_track_wraps_around_the_circle():
    score = np.zeros((6, 12))
    score[:3, 11] = 1.0
    score[3:, 1] = 1.0
    track = smooth_yaw_track(score, max_step_bins=2, step_penalty=0.01)
    assert list(track[:3]) == [11, 11, 11] and list(track[3:]) == [1, 1, 1]


def test_wander_is_smooth_and_bounded():
    w = wander(np.random.default_rng(0), 200, 40.0)
    assert np.abs(w).max() <= 1.0
    assert np.abs(np.diff(w)).max() < 2 * np.pi / 40.0 * 1.7
    assert w.std() > 0.1


def test_poses_look_along_yaw_and_pitch_from_their_positions():
    rng = np.random.default_rng(1)
    n = 20
    plan = PathPlan(
        rng.uniform(-3, 3, (n, 3)),
        rng.uniform(-4, 4, n),
        rng.uniform(-0.5, 0.5, n),
        rng.uniform(-0.1, 0.1, n),
    )
    poses = plan.world_to_camera()
    for pose, p, yaw, pitch, roll in zip(
        poses, plan.positions, plan.yaw, plan.pitch, plan.roll, strict=True
    ):
        R = pose[:3, :3]
        assert pytest.approx(np.eye(3), abs=1e-12) == R @ R.T
        assert np.linalg.det(R) == pytest.approx(1.0)
        assert -R.T @ pose[:3, 3] == pytest.approx(p)
        forward = np.array(
            [np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), np.sin(pitch)]
        )
        assert R[2] == pytest.approx(forward)
        level_right = np.cross(forward, [0.0, 0.0, 1.0])
        level_right /= np.linalg.norm(level_right)
        assert np.arccos(np.clip(R[0] @ level_right, -1, 1)) == pytest.approx(abs(roll), abs=1e-6)


def test_roll_turns_the_image_about_the_optical_axis():
    still = PathPlan(np.zeros((1, 3)), np.zeros(1), np.zeros(1), np.zeros(1)).world_to_camera()[0]
    rolled = PathPlan(
        np.zeros((1, 3)), np.zeros(1), np.zeros(1), np.full(1, 0.2)
    ).world_to_camera()[0]
    assert still[0, :3] @ rolled[0, :3] == pytest.approx(np.cos(0.2))
    assert still[2, :3] == pytest.approx(rolled[2, :3])
    assert still[1, 2] == pytest.approx(-1.0) and rolled[1, 2] > -1.0 + 1e-3


def test_waypoint_walk_stays_on_the_walkable_floor():
    room = Rect(0.0, 0.0, 5.0, 4.0)
    walkable = walkable_map(room, [Rect(2.0, 1.5, 3.0, 2.5)], wall_margin=0.5, obstacle_margin=0.4)
    walk = waypoint_walk(walkable, 12.0, np.random.default_rng(3))
    assert walk is not None
    assert np.linalg.norm(np.diff(walk, axis=0), axis=1).sum() >= 12.0
    assert np.all(walkable.walkable(walk))
    assert walk[:, 0].min() >= 0.5 - 1e-9 and walk[:, 0].max() <= 4.5 + 1e-9


def test_waypoint_walk_gives_up_on_a_floor_too_small():
    room = Rect(0.0, 0.0, 1.3, 1.3)
    walkable = walkable_map(room, [], wall_margin=0.6, obstacle_margin=0.4)
    assert waypoint_walk(walkable, 5.0, np.random.default_rng(0)) is None
