"""Segmentation backends: Felzenszwalb superpixels and a tiny random SAM loaded offline."""

from __future__ import annotations

import numpy as np
import pytest

from g4splat.core.errors import UserError
from g4splat.planes.config import PlanesConfig, SamConfig, SegmentationBackend, SuperpixelConfig
from g4splat.planes.segmentation import (
    SamSegmenter,
    SuperpixelSegmenter,
    box_nms,
    make_segmenter,
    mask_boxes,
    point_grid,
    stability_scores,
)

H, W = 60, 80


def facing_normals():
    n = np.zeros((H, W, 3), np.float32)
    n[..., 2] = -1.0
    return n


def dominant_segment(masks, region):
    """The fraction of `region` covered by the one mask that covers most of it."""
    return max((m & region).sum() for m in masks) / region.sum()


def test_superpixels_separate_colours_and_creases_but_not_texture():
    rng = np.random.default_rng(0)
    image = np.zeros((H, W, 3), np.uint8)
    image[:, : W // 2] = (200, 60, 60)
    image[:, W // 2 :] = (60, 60, 200)
    image = np.clip(image + rng.normal(0, 4, image.shape), 0, 255).astype(np.uint8)
    masks = SuperpixelSegmenter(SuperpixelConfig()).segment(image, facing_normals())
    assert masks.dtype == bool and masks.shape[1:] == (H, W)
    assert np.all(masks.sum(axis=0) == 1), "superpixels partition the image"
    left = np.zeros((H, W), bool)
    left[:, : W // 2] = True
    assert dominant_segment(masks, left) > 0.9 and dominant_segment(masks, ~left) > 0.9
    assert not np.any([(m & left).any() and (m & ~left).any() for m in masks]), "no segment spans both colours"
    # One colour, two normals (a corner between two walls painted alike).
    grey = np.full((H, W, 3), 128, np.uint8)
    normals = facing_normals()
    normals[:, W // 2 :] = (0.7, 0.0, -0.7)
    masks = SuperpixelSegmenter(SuperpixelConfig()).segment(grey, normals)
    assert not np.any([(m & left).any() and (m & ~left).any() for m in masks])


def test_point_grid_covers_the_image_at_cell_centres():
    grid = point_grid(16, 320, 240)
    assert grid.shape == (256, 2)
    assert grid[:, 0].min() == pytest.approx(10.0) and grid[:, 0].max() == pytest.approx(310.0)
    assert grid[:, 1].min() == pytest.approx(7.5) and grid[:, 1].max() == pytest.approx(232.5)


def test_stability_score_and_box_nms():
    logits = np.full((2, 10, 10), -5.0)
    logits[0, 2:8, 2:8] = 5.0  # a sharp mask: stable
    logits[1] = np.linspace(-1.5, 1.5, 10)[None, :]  # a soft ramp: unstable
    s = stability_scores(logits, 0.0, 1.0)
    assert s[0] == 1.0 and s[1] < 0.5
    masks = np.zeros((3, 20, 20), bool)
    masks[0, 2:10, 2:10] = True
    masks[1, 2:10, 3:10] = True  # nearly the same box as mask 0
    masks[2, 12:18, 12:18] = True
    boxes = mask_boxes(masks)
    np.testing.assert_array_equal(boxes[0], [2, 2, 9, 9])
    keep = box_nms(boxes, np.array([0.8, 0.9, 0.5]), 0.8)
    assert keep.tolist() == [1, 2]
    assert box_nms(boxes, np.array([0.8, 0.9, 0.5]), 0.99).tolist() == [1, 0, 2]


def save_tiny_sam(folder):
    import torch
    from transformers import SamConfig as HfSamConfig
    from transformers import SamImageProcessor, SamModel, SamProcessor

    size = 64
    config = HfSamConfig(
        vision_config=dict(
            hidden_size=32, output_channels=32, num_hidden_layers=2, num_attention_heads=2, image_size=size,
            patch_size=8, window_size=4, global_attn_indexes=[1], num_pos_feats=16, mlp_dim=64,
        ),
        prompt_encoder_config=dict(hidden_size=32, image_size=size, patch_size=8),
        mask_decoder_config=dict(hidden_size=32, mlp_dim=64, num_hidden_layers=2, num_attention_heads=2, iou_head_hidden_dim=32),
    )  # fmt: skip
    torch.manual_seed(0)
    SamModel(config).eval().save_pretrained(folder)
    processor = SamImageProcessor(
        size={"longest_edge": size},
        pad_size={"height": size, "width": size},
        mask_size={"longest_edge": size // 4},
        mask_pad_size={"height": size // 4, "width": size // 4},
    )
    SamProcessor(processor).save_pretrained(folder)


def test_tiny_random_sam_loads_offline_and_yields_masks(tmp_path, monkeypatch):
    pytest.importorskip("transformers")
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    save_tiny_sam(tmp_path / "sam")
    # A random network's scores are meaningless: accept every mask, keep the NMS.
    config = SamConfig(points_per_side=3, points_per_batch=5, pred_iou_threshold=0.0, stability_threshold=0.0)
    planes = PlanesConfig(segmentation=SegmentationBackend.SAM, weights_dir=tmp_path, sam=config)
    segmenter = make_segmenter(planes)
    assert isinstance(segmenter, SamSegmenter)
    image = (np.random.default_rng(0).uniform(0, 255, (H, W, 3))).astype(np.uint8)
    masks = segmenter.segment(image, facing_normals())
    assert masks.dtype == bool and masks.ndim == 3 and masks.shape[1:] == (H, W)
    assert 1 <= len(masks) <= 3 * 9
    assert masks.reshape(len(masks), -1).any(axis=1).all(), "empty masks are dropped"
    boxes = mask_boxes(masks)
    assert len(box_nms(boxes, np.ones(len(masks)), 0.8)) == len(masks), "survivors do not overlap above 0.8"
    # Its logits are all near 0, so no mask survives the default stability filter (0.85).
    strict = SamSegmenter(segmenter.model, segmenter.processor, SamConfig(points_per_side=2, pred_iou_threshold=0.0))
    assert len(strict.segment(image, facing_normals())) == 0


def test_sam_without_weights_is_a_clear_error(tmp_path):
    with pytest.raises(UserError, match="SAM weights not found"):
        make_segmenter(PlanesConfig(segmentation=SegmentationBackend.SAM, weights_dir=tmp_path))
