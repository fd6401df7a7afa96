from __future__ import annotations

import math

import numpy as np
import pytest
from skimage.metrics import structural_similarity

from g4splat.eval.image_metrics import gaussian_window, psnr, ssim, ssim_map, to_unit_float


def random_image(seed: int, shape=(64, 80, 3)) -> np.ndarray:
    return np.random.default_rng(seed).uniform(0.0, 1.0, shape)


def smooth_image(seed: int, shape=(64, 80, 3)) -> np.ndarray:
    """A photo-like image: low-frequency colour fields, values inside [0.2, 0.8]."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0 : shape[0], 0 : shape[1]] / 20.0
    channels = [
        0.5 + 0.3 * np.sin(x * rng.uniform(0.5, 2) + y * rng.uniform(0.5, 2) + rng.uniform(0, 6))
        for _ in range(shape[2])
    ]
    return np.stack(channels, axis=-1)


@pytest.mark.parametrize("sigma", [0.01, 0.05, 0.1])
def test_psnr_of_gaussian_noise_matches_its_variance(sigma):
    gt = np.full((256, 256, 3), 0.5)
    noisy = gt + np.random.default_rng(0).normal(0.0, sigma, gt.shape)
    assert psnr(noisy, gt) == pytest.approx(10 * math.log10(1 / sigma**2), abs=0.05)


def test_psnr_of_identical_images_is_infinite():
    image = random_image(1)
    assert psnr(image, image) == math.inf


def test_ssim_of_identical_images_is_one():
    image = smooth_image(2)
    assert ssim(image, image) == pytest.approx(1.0, abs=1e-12)


def test_ssim_decreases_with_noise():
    gt = smooth_image(3)
    rng = np.random.default_rng(3)
    values = [ssim(np.clip(gt + rng.normal(0, s, gt.shape), 0, 1), gt) for s in (0.01, 0.05, 0.2)]
    assert 1.0 > values[0] > values[1] > values[2]


@pytest.mark.parametrize("kind", ["random", "noisy_copy"])
def test_ssim_map_matches_scikit_image_away_from_borders(kind):
    gt = random_image(4)
    if kind == "random":
        pred = random_image(5)
    else:
        pred = np.clip(gt + np.random.default_rng(5).normal(0, 0.1, gt.shape), 0, 1)
    _, reference = structural_similarity(
        pred,
        gt,
        channel_axis=2,
        gaussian_weights=True,
        sigma=1.5,
        use_sample_covariance=False,
        data_range=1.0,
        full=True,
    )
    ours = ssim_map(pred, gt)
    pad = 5
    np.testing.assert_allclose(ours[pad:-pad, pad:-pad], reference[pad:-pad, pad:-pad], atol=1e-9)


def test_mean_ssim_over_the_interior_equals_scikit_image():
    gt = smooth_image(6, shape=(128, 160, 3))
    pred = np.clip(gt + np.random.default_rng(6).normal(0, 0.05, gt.shape), 0, 1)
    reference = structural_similarity(
        pred,
        gt,
        channel_axis=2,
        gaussian_weights=True,
        sigma=1.5,
        use_sample_covariance=False,
        data_range=1.0,
    )
    # scikit-image averages the map without its 5-pixel border; 3DGS (and `ssim`) keep the
    # zero-padded border in the mean, so the two scalars differ by the border alone.
    assert ssim_map(pred, gt)[5:-5, 5:-5].mean() == pytest.approx(reference, abs=1e-9)


def test_gaussian_window_is_normalised_and_symmetric():
    taps = gaussian_window(11, 1.5)
    assert taps.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(taps, taps[::-1])
    assert taps.argmax() == 5


def test_uint8_images_are_scaled_to_unit_range():
    image = np.array([[[0, 128, 255]]], dtype=np.uint8)
    np.testing.assert_allclose(to_unit_float(image), [[[0.0, 128 / 255, 1.0]]])


def test_size_mismatch_is_rejected():
    with pytest.raises(ValueError, match="differ"):
        psnr(np.zeros((4, 4, 3)), np.zeros((4, 5, 3)))
