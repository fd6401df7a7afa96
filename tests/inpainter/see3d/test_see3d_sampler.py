"""See3D's sampler pieces: the condition blend schedule, timesteps, pre/post-processing, groups."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from g4splat_inpainter.backends.see3d import preprocess
from g4splat_inpainter.backends.see3d.backend import frames_per_group, target_groups
from g4splat_inpainter.backends.see3d.config import See3DSettings
from g4splat_inpainter.backends.see3d.sampler import condition_blend_weight, make_scheduler, sampling_timesteps
from g4splat_inpainter.backends.see3d.weights import SCHEDULER


def test_blend_weight_follows_the_released_schedule():
    settings = See3DSettings()
    t = torch.tensor([999.0, 200.0, 130.0, 60.0, 59.0, 0.0])
    w = condition_blend_weight(t, settings)
    expected = [1.0, 1.0, 0.9, 0.8, 0.8 * np.exp(-0.075), 0.8 * np.exp(-0.075 * 60)]
    np.testing.assert_allclose(w.numpy(), expected, rtol=1e-6)


def test_trailing_timesteps_start_at_999_and_the_reference_variant_has_53():
    scheduler = make_scheduler(dict(SCHEDULER))
    steps = sampling_timesteps(scheduler, 50, See3DSettings())
    assert len(steps) == 50 and int(steps[0]) == 999 and int(steps[-1]) == 19
    assert scheduler.config.rescale_betas_zero_snr and scheduler.alphas_cumprod[-1] < 1e-6
    reference = sampling_timesteps(scheduler, 50, See3DSettings(reference_timesteps=True))
    assert len(reference) == 53 and int(reference[0]) == 999 and int(reference[1]) == 980


def test_non_square_references_become_two_squares_covering_the_long_side():
    wide = np.zeros((100, 300, 3), dtype=np.uint8)
    wide[:, :10] = 255
    wide[:, -10:] = 128
    left, right = preprocess.reference_squares(wide, 64)
    assert left.shape == right.shape == (64, 64, 3)
    assert left[:, 0].mean() > 200 and right[:, -1].mean() == pytest.approx(128, abs=8)
    tall = np.zeros((300, 100, 3), dtype=np.uint8)
    assert [s.shape for s in preprocess.reference_squares(tall, 64)] == [(64, 64, 3)] * 2
    assert len(preprocess.reference_squares(np.zeros((50, 50, 3), dtype=np.uint8), 64)) == 1


def test_completions_go_back_to_the_target_size_with_its_seen_pixels():
    render = np.full((30, 40, 3), 50, dtype=np.uint8)
    seen = np.zeros((30, 40), dtype=bool)
    seen[:, :20] = True
    out = preprocess.completion_to_target(np.full((64, 64, 3), 200, dtype=np.uint8), render, seen)
    assert out.shape == (30, 40, 3)
    assert (out[seen] == 50).all() and (out[~seen] == 200).all()


def test_masks_are_thresholded_after_resizing():
    seen = np.zeros((32, 32), dtype=bool)
    seen[:, :16] = True
    _, mask = preprocess.target_square(np.zeros((32, 32, 3), dtype=np.uint8), seen, 64, 0.9)
    assert mask.shape == (64, 64) and mask[:, :30].all() and not mask[:, 34:].any()


def test_a_budget_splits_targets_into_groups_that_keep_every_reference():
    assert target_groups(10, 5, None, carry=True) == [list(range(10))]
    assert target_groups(10, 5, 15, carry=True) == [list(range(10))]
    groups = target_groups(10, 5, 9, carry=True)
    assert groups == [[0, 1, 2, 3], [4, 5, 6], [7, 8, 9]]
    assert sorted(i for g in groups for i in g) == list(range(10))
    assert frames_per_group(None, 512, 2, False) is None
    assert frames_per_group(40.0, 512, 2, False) > frames_per_group(20.0, 512, 2, False) >= 1
    assert frames_per_group(20.0, 512, 2, True) > frames_per_group(20.0, 512, 2, False)
