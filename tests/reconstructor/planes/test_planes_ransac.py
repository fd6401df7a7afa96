"""RANSAC and the regularised least-squares plane fit."""

from __future__ import annotations

import numpy as np
import pytest

from g4splat.planes.ransac_fit import least_squares_plane, ransac_plane


def noisy_plane_with_outliers(seed: int, n: int = 2000, outlier_fraction: float = 0.3):
    rng = np.random.default_rng(seed)
    normal = np.array([0.3, -0.5, 0.8])
    normal /= np.linalg.norm(normal)
    u = np.cross(normal, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    inliers = int(n * (1 - outlier_fraction))
    ab = rng.uniform(-2, 2, (inliers, 2))
    on_plane = np.array([0.5, 1.0, 2.0]) + ab[:, :1] * u + ab[:, 1:] * v
    on_plane += rng.normal(0, 0.003, (inliers, 1)) * normal
    # Outliers on one side of the plane (as clutter in front of a wall), so they bias a plain fit.
    outliers = rng.uniform(-3, 3, (n - inliers, 3)) + np.array([0.5, 1.0, 2.0]) + 0.5 * normal
    points = np.concatenate([on_plane, outliers])
    is_inlier = np.arange(n) < inliers
    perm = rng.permutation(n)
    return points[perm], is_inlier[perm], normal, float(normal @ np.array([0.5, 1.0, 2.0]))


def test_ransac_recovers_a_plane_from_noisy_points_with_30_percent_outliers():
    points, truth, normal, offset = noisy_plane_with_outliers(0)
    result = ransac_plane(points, residual=0.01, trials=1000, seed=3, prior_normal=normal)
    assert np.degrees(np.arccos(min(1.0, result.plane.normal @ normal))) < 0.5
    assert abs(result.plane.offset - offset) < 0.005
    # Nearly all true inliers are found; outliers fall within 1 cm of the plane only by chance.
    assert (result.inliers & truth).sum() > 0.97 * truth.sum()
    assert (result.inliers & ~truth).sum() < 0.02 * (~truth).sum()


def test_plain_least_squares_is_ruined_by_the_same_outliers():
    points, _, normal, offset = noisy_plane_with_outliers(0)
    plain = least_squares_plane(points).oriented(normal)
    assert abs(plain.offset - offset) > 0.05


def test_ransac_is_deterministic_per_seed():
    points, *_ = noisy_plane_with_outliers(1, outlier_fraction=0.6)
    a = ransac_plane(points, residual=0.01, trials=50, seed=7)
    b = ransac_plane(points, residual=0.01, trials=50, seed=7)
    np.testing.assert_array_equal(a.plane.normal, b.plane.normal)
    np.testing.assert_array_equal(a.inliers, b.inliers)
    others = [ransac_plane(points, residual=0.01, trials=3, seed=s).inliers.sum() for s in range(8)]
    assert len(set(others)) > 1, "different seeds draw different hypotheses"


def test_normal_prior_pulls_the_refit_halfway_at_weight_one():
    rng = np.random.default_rng(2)
    # A plane tilted 4 degrees from the prior about the x axis, points spread evenly in-plane.
    tilt = np.radians(4.0)
    truth = np.array([0.0, -np.sin(tilt), np.cos(tilt)])
    xy = rng.uniform(-1, 1, (4000, 2))
    pts = np.stack([xy[:, 0], xy[:, 1] * np.cos(tilt), xy[:, 1] * np.sin(tilt)], 1)
    assert np.abs(pts @ truth).max() < 1e-9
    prior = np.array([0.0, 0.0, 1.0])
    angle = lambda n: np.degrees(np.arccos(min(1.0, abs(n @ prior))))  # noqa: E731
    assert angle(least_squares_plane(pts).normal) == pytest.approx(4.0, abs=1e-6)
    # The in-plane variances differ (x: 1/3, tilted y: 1/3), so weight 1 halves the tilt.
    half = least_squares_plane(pts, prior, prior_weight=1.0)
    assert angle(half.normal) == pytest.approx(2.0, abs=0.1)
    strong = least_squares_plane(pts, prior, prior_weight=100.0)
    assert angle(strong.normal) < 0.1
    assert half.normal @ prior > 0, "oriented like the prior"


def test_fits_refuse_too_few_points():
    with pytest.raises(ValueError):
        least_squares_plane(np.zeros((2, 3)))
    with pytest.raises(ValueError):
        ransac_plane(np.zeros((2, 3)), residual=0.01, trials=10, seed=0)
