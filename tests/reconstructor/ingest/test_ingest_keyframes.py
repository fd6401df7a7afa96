from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from g4splat.ingest.keyframes import laplacian_variance, min_keyframe_gap, select_keyframes


def test_laplacian_variance_ranks_blur_below_detail():
    rng = np.random.default_rng(0)
    sharp = rng.uniform(0, 255, (60, 80))
    blurred = [ndimage.gaussian_filter(sharp, sigma) for sigma in (0.7, 1.5, 3.0)]
    scores = [laplacian_variance(g) for g in [sharp, *blurred]]
    assert scores == sorted(scores, reverse=True) and scores[-1] < 0.05 * scores[0]
    assert laplacian_variance(np.full((10, 10), 7.0)) == 0.0
    ramp = np.add.outer(np.arange(20.0), 2 * np.arange(30.0))
    assert laplacian_variance(ramp) == pytest.approx(0.0), "a linear ramp has no curvature"
    with pytest.raises(ValueError):
        laplacian_variance(np.zeros((2, 50)))


def test_the_sharpest_frame_of_each_stretch_is_kept():
    sharpness = np.ones(100)
    best = [7, 23, 40, 55, 78, 93]  # one in each of the six stretches of ~17 frames
    sharpness[best] = 10.0
    assert select_keyframes(sharpness, target=6, min_gap=1) == best


def test_picks_keep_their_distance_even_when_sharp_frames_bunch_up():
    rng = np.random.default_rng(1)
    sharpness = rng.uniform(0, 1, 300)
    sharpness[95:105] = 50.0  # a burst of sharp frames around a stretch boundary
    gap = min_keyframe_gap(300, 10, 0.5)
    assert gap == 15
    picks = select_keyframes(sharpness, target=10, min_gap=gap)
    assert np.all(np.diff(picks) >= gap)
    assert 8 <= len(picks) <= 10
    assert sum(95 <= p < 105 for p in picks) == 1
    # Every stretch of the video is covered: no gap between picks much beyond two stretches.
    assert np.diff([0, *picks, 300]).max() <= 2 * 300 / 10 + gap


def test_short_videos_keep_every_frame_and_bad_arguments_are_refused():
    assert select_keyframes(np.arange(5.0), target=8, min_gap=3) == [0, 1, 2, 3, 4]
    assert min_keyframe_gap(10, 20, 0.5) == 1
    with pytest.raises(ValueError):
        select_keyframes(np.ones(10), target=0, min_gap=1)
