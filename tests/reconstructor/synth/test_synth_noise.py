from __future__ import annotations

import numpy as np
import pytest

from g4splat.synth.noise import band_weight, fbm, grid_lines, hash2, value_noise


def test_hash_is_uniform_deterministic_and_takes_negative_and_float_lattice_points():
    rng = np.random.default_rng(0)
    ix = rng.integers(-10_000, 10_000, 50_000)
    iy = rng.integers(-10_000, 10_000, 50_000)
    h = hash2(ix, iy, 7)
    assert h.min() >= 0.0 and h.max() < 1.0
    assert abs(h.mean() - 0.5) < 0.01
    assert np.histogram(h, bins=10, range=(0, 1))[0].min() > 4500
    assert np.array_equal(
        h, hash2(ix.astype(np.float64), iy.astype(np.float32), np.full(50_000, 7))
    )
    assert not np.array_equal(h, hash2(ix, iy, 8))


def test_value_noise_interpolates_lattice_values_continuously():
    x = np.array([3.0, -2.0])
    y = np.array([5.0, 4.0])
    assert value_noise(x, y, 3) == pytest.approx(hash2(x, y, 3), abs=1e-6)
    t = np.linspace(0.0, 4.0, 4001).astype(np.float32)
    line = value_noise(t, np.full_like(t, 0.3), 1)
    assert np.abs(np.diff(line)).max() < 0.01


def test_band_weight_fades_between_four_and_two_pixels_per_cycle():
    footprint = np.array([0.1, 0.25, 0.375, 0.5, 1.0])
    assert band_weight(1.0, footprint) == pytest.approx([1.0, 1.0, 0.5, 0.0, 0.0])
    assert band_weight(4.0, footprint / 4) == pytest.approx([1.0, 1.0, 0.5, 0.0, 0.0])


def test_fbm_is_mean_grey_and_loses_its_detail_with_distance():
    rng = np.random.default_rng(1)
    x, y = (rng.uniform(-50, 50, 20_000).astype(np.float32) for _ in range(2))
    near = fbm(x, y, 5, np.full_like(x, 1e-3), octaves=5)
    far = fbm(x, y, 5, np.full_like(x, 10.0), octaves=5)
    assert abs(near.mean() - 0.5) < 0.02
    assert near.std() > 0.08
    assert far == pytest.approx(np.full_like(far, 0.5))


def test_grid_lines_cover_their_width_up_close_and_their_share_far_away():
    period, width = 0.3, 0.01
    u = np.linspace(0.0, 0.6, 60_001)
    close = grid_lines(u, period, width, np.full_like(u, 1e-4))
    assert close.mean() == pytest.approx(width / period, rel=0.05)
    assert close[0] == pytest.approx(1.0) and close[15_000] == pytest.approx(0.0)
    far = grid_lines(u, period, width, np.full_like(u, 1.0))
    assert far == pytest.approx(np.full_like(u, width / period))
