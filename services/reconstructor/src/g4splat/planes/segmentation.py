"""Instance masks that cut normal clusters into planes: SAM or weight-free superpixels.

Both backends answer `segment(image, normals) -> [M, H, W] bool`. SAM is the paper's choice
(automatic prompting with a point grid, stability and box-NMS filtering); the superpixel
backend is Felzenszwalb's graph segmentation on colour and normals, for machines without SAM
weights.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from g4splat.core.errors import UserError
from g4splat.planes.config import PlanesConfig, SamConfig, SegmentationBackend, SuperpixelConfig

SAM_WEIGHTS_SUBDIR = "sam"
"""Where SAM's save_pretrained folder sits inside the weights folder."""


class Segmenter(Protocol):
    def segment(self, image: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """Instance masks of one view.

        Args:
            image: [H, W, 3] uint8 RGB.
            normals: [H, W, 3] unit normals (camera frame), NaN where unknown.
        Returns:
            [M, H, W] bool masks (they may overlap).
        """
        ...


def _resize_nearest(labels: np.ndarray, height: int, width: int) -> np.ndarray:
    rows = np.minimum((np.arange(height) + 0.5) * labels.shape[0] / height, labels.shape[0] - 1).astype(int)
    cols = np.minimum((np.arange(width) + 0.5) * labels.shape[1] / width, labels.shape[1] - 1).astype(int)
    return labels[rows[:, None], cols[None, :]]


class SuperpixelSegmenter:
    """Felzenszwalb segmentation (scikit-image) of [RGB, w x normal] per pixel."""

    def __init__(self, config: SuperpixelConfig) -> None:
        self.config = config

    def segment(self, image: np.ndarray, normals: np.ndarray) -> np.ndarray:
        from PIL import Image
        from skimage.segmentation import felzenszwalb

        c = self.config
        h, w = image.shape[:2]
        factor = min(1.0, c.max_side / max(h, w))
        sh, sw = max(1, round(h * factor)), max(1, round(w * factor))
        rgb = np.asarray(Image.fromarray(image).resize((sw, sh), Image.BILINEAR), dtype=np.float64) / 255.0
        n = np.nan_to_num(normals.astype(np.float64))
        n_small = np.stack(
            [np.asarray(Image.fromarray(n[..., i].astype(np.float32)).resize((sw, sh), Image.BILINEAR)) for i in range(3)],
            axis=-1,
        )
        features = np.concatenate([c.colour_weight * rgb, c.normal_weight * n_small], axis=-1)
        min_size = max(1, int(c.min_size_fraction * sh * sw))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # "image with third dimension of 6": intended
            segments = felzenszwalb(features, scale=c.scale, sigma=c.sigma, min_size=min_size, channel_axis=-1)
        labels = _resize_nearest(segments, h, w)
        return labels[None] == np.arange(int(labels.max()) + 1)[:, None, None]


def colour_regions(image: np.ndarray, superpixel: SuperpixelConfig, scale: float) -> np.ndarray:
    """[H, W] int superpixel ids of an image [H, W, 3] uint8 (every pixel in one): the superpixel
    segmenter on colour alone at Felzenszwalb scale `scale`."""
    fine = superpixel.model_copy(update={"scale": scale, "colour_weight": 1.0, "normal_weight": 0.0})
    masks = SuperpixelSegmenter(fine).segment(image, np.zeros(image.shape, dtype=np.float32))
    return np.argmax(masks, axis=0)


def point_grid(points_per_side: int, width: int, height: int) -> np.ndarray:
    """[P, 2] pixel (x, y) prompts at the centres of a points_per_side^2 grid (SAM's layout)."""
    offsets = (np.arange(points_per_side) + 0.5) / points_per_side
    xs, ys = np.meshgrid(offsets * width, offsets * height)
    return np.stack([xs.ravel(), ys.ravel()], axis=1)


def stability_scores(logits: np.ndarray, threshold: float, offset: float) -> np.ndarray:
    """[M] IoU of {logits > threshold + offset} and {logits > threshold - offset} per mask [M, H, W]."""
    flat = logits.reshape(len(logits), -1)
    inner = (flat > threshold + offset).sum(axis=1)
    outer = (flat > threshold - offset).sum(axis=1)
    return np.where(outer > 0, inner / np.maximum(outer, 1), 0.0)


def mask_boxes(masks: np.ndarray) -> np.ndarray:
    """[M, 4] (x0, y0, x1, y1) inclusive pixel boxes of [M, H, W] bool masks (zeros when empty)."""
    boxes = np.zeros((len(masks), 4))
    for i, m in enumerate(masks):
        ys, xs = np.nonzero(m)
        if len(xs):
            boxes[i] = (xs.min(), ys.min(), xs.max(), ys.max())
    return boxes


def box_nms(boxes: np.ndarray, scores: np.ndarray, iou_threshold: float) -> np.ndarray:
    """Indices kept by greedy non-maximum suppression, best score first.

    Args:
        boxes: [M, 4] inclusive pixel boxes (x0, y0, x1, y1); scores: [M].
        iou_threshold: a box overlapping a kept one by more than this IoU is dropped.
    """
    order = np.argsort(-scores, kind="stable")
    area = (boxes[:, 2] - boxes[:, 0] + 1) * (boxes[:, 3] - boxes[:, 1] + 1)
    keep: list[int] = []
    for i in order:
        if keep:
            k = np.array(keep)
            ix = np.minimum(boxes[k, 2], boxes[i, 2]) - np.maximum(boxes[k, 0], boxes[i, 0]) + 1
            iy = np.minimum(boxes[k, 3], boxes[i, 3]) - np.maximum(boxes[k, 1], boxes[i, 1]) + 1
            inter = np.clip(ix, 0, None) * np.clip(iy, 0, None)
            iou = inter / (area[k] + area[i] - inter)
            if np.any(iou > iou_threshold):
                continue
        keep.append(int(i))
    return np.array(keep, dtype=np.int64)


class SamSegmenter:
    """SAM automatic masks: a prompt grid, three masks per prompt, filtered and de-duplicated."""

    def __init__(self, model: Any, processor: Any, config: SamConfig, device: str = "cpu") -> None:
        self.model = model
        self.processor = processor
        self.config = config
        self.device = device

    @classmethod
    def load(cls, folder: Path, config: SamConfig, device: str = "cpu") -> SamSegmenter:
        """Load SamModel and SamProcessor from a save_pretrained folder, offline.

        Raises:
            UserError: the folder holds no model.
        """
        folder = Path(folder)
        if not (folder / "config.json").is_file():
            raise UserError(
                f"SAM weights not found in {folder}: put a transformers save_pretrained folder of "
                "SamModel + SamProcessor there (e.g. facebook/sam-vit-base) or use "
                "planes.segmentation=superpixel",
                code="missing_weights",
            )
        os.environ.setdefault("HF_HUB_OFFLINE", "1")
        try:
            from transformers import SamModel, SamProcessor
        except ImportError as exc:
            raise UserError(
                "the sam backend needs transformers: pip install 'g4splat-reconstructor[models]'",
                code="missing_dependency",
            ) from exc
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            processor = SamProcessor.from_pretrained(folder, local_files_only=True)
        model = SamModel.from_pretrained(folder, local_files_only=True).to(device).eval()
        return cls(model, processor, config, device)

    def segment(self, image: np.ndarray, normals: np.ndarray) -> np.ndarray:
        import torch

        c = self.config
        h, w = image.shape[:2]
        inputs = self.processor(images=image, return_tensors="pt")
        original = inputs["original_sizes"]
        reshaped = inputs["reshaped_input_sizes"]
        scale = reshaped[0].double() / original[0].double()
        grid = point_grid(c.points_per_side, w, h)
        prompts = torch.from_numpy(grid) * torch.stack([scale[1], scale[0]])
        masks_out, scores_out = [], []
        with torch.no_grad():
            embeddings = self.model.get_image_embeddings(inputs["pixel_values"].to(self.device))
            for start in range(0, len(prompts), c.points_per_batch):
                batch = prompts[start : start + c.points_per_batch].float()[None, :, None, :].to(self.device)
                labels = torch.ones(batch.shape[:3], dtype=torch.long, device=self.device)
                out = self.model(
                    image_embeddings=embeddings, input_points=batch, input_labels=labels, multimask_output=True
                )
                logits = self.processor.image_processor.post_process_masks(
                    out.pred_masks.cpu(), original, reshaped, binarize=False
                )[0]
                logits = logits.reshape(-1, h, w).numpy()
                iou = out.iou_scores.cpu().reshape(-1).numpy()
                stable = stability_scores(logits, 0.0, c.stability_offset)
                keep = (iou >= c.pred_iou_threshold) & (stable >= c.stability_threshold)
                masks = logits[keep] > 0.0
                nonempty = masks.any(axis=(1, 2))
                masks_out.append(masks[nonempty])
                scores_out.append(iou[keep][nonempty])
        masks = np.concatenate(masks_out) if masks_out else np.zeros((0, h, w), bool)
        scores = np.concatenate(scores_out) if scores_out else np.zeros(0)
        if len(masks) == 0:
            return masks
        return masks[box_nms(mask_boxes(masks), scores, c.box_nms_threshold)]


def sam_folder(config: PlanesConfig) -> Path:
    """`<weights_dir>/sam`, the weights folder taken from the config (the job fills it from the
    service settings), else `weights/sam`."""
    root = config.weights_dir or Path("weights")
    return Path(root) / SAM_WEIGHTS_SUBDIR


def make_segmenter(config: PlanesConfig, device: str = "cpu") -> Segmenter:
    """The configured backend, loaded (SAM from `sam_folder(config)`)."""
    if config.segmentation is SegmentationBackend.SAM:
        return SamSegmenter.load(sam_folder(config), config.sam, device)
    return SuperpixelSegmenter(config.superpixel)
