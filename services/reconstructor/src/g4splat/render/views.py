"""A training view: a posed image and, optionally, supervision depth and normals."""

from __future__ import annotations

from dataclasses import dataclass, replace

import torch
from g4splat_shared.camera import Camera
from torch import Tensor
from torch.nn import functional as F


@dataclass(frozen=True)
class TrainView:
    """One view the surfels are fitted to.

    Attributes:
        camera: its camera; sizes must match `image`.
        image: [H, W, 3] float in [0, 1].
        depth: [H, W] supervision z-depth (scene units); NaN (or <= 0) marks invalid pixels.
        normals: [H, W, 3] supervision normals in the camera frame (OpenCV axes).
        weight: RGB loss weight (generated views use 0.01, as the G4Splat code does).
        name: image name, for logs.
        supervision_mask: [H, W] bool, False where depth/normals must be ignored.
    """

    camera: Camera
    image: Tensor
    depth: Tensor | None = None
    normals: Tensor | None = None
    weight: float = 1.0
    name: str = ""
    supervision_mask: Tensor | None = None

    def __post_init__(self) -> None:
        h, w = self.camera.height, self.camera.width
        if tuple(self.image.shape) != (h, w, 3):
            raise ValueError(f"view {self.name!r}: image must be [{h}, {w}, 3], got {list(self.image.shape)}")
        if self.depth is not None and tuple(self.depth.shape) != (h, w):
            raise ValueError(f"view {self.name!r}: depth must be [{h}, {w}], got {list(self.depth.shape)}")
        if self.normals is not None and tuple(self.normals.shape) != (h, w, 3):
            raise ValueError(f"view {self.name!r}: normals must be [{h}, {w}, 3], got {list(self.normals.shape)}")
        if self.supervision_mask is not None and tuple(self.supervision_mask.shape) != (h, w):
            raise ValueError(f"view {self.name!r}: supervision_mask must be [{h}, {w}]")
        if self.weight < 0:
            raise ValueError(f"view {self.name!r}: weight must be >= 0, got {self.weight}")

    @property
    def has_structure(self) -> bool:
        """Whether this view carries supervision depth."""
        return self.depth is not None


def _invalid_depth(depth: Tensor, mask: Tensor | None) -> Tensor:
    invalid = ~torch.isfinite(depth) | (torch.nan_to_num(depth, nan=0.0) <= 0)
    if mask is not None:
        invalid |= ~mask.bool()
    return invalid


def resize_view(view: TrainView, downscale: float) -> TrainView:
    """The view at 1/downscale resolution (each side rounded, at least 1 pixel).

    Colour is area-averaged; depth and normals are averaged over the valid pixels of each
    output pixel's footprint (a pixel with no valid input becomes NaN / masked); normals are
    renormalised. The camera goes through `Camera.resized`.
    """
    if downscale == 1.0:
        return view
    cam = view.camera
    w = max(1, round(cam.width / downscale))
    h = max(1, round(cam.height / downscale))

    def area(t: Tensor) -> Tensor:
        return F.interpolate(t.permute(2, 0, 1)[None], size=(h, w), mode="area")[0].permute(1, 2, 0)

    image = area(view.image.float()).clamp(0.0, 1.0)
    depth = normals = mask = None
    if view.depth is not None or view.normals is not None:
        source = view.depth if view.depth is not None else torch.ones(cam.height, cam.width)
        invalid = _invalid_depth(source, view.supervision_mask)
        valid = (~invalid).float()[..., None]
        coverage = area(valid)[..., 0]
        mask = coverage > 0
        if view.depth is not None:
            summed = area(torch.nan_to_num(view.depth, nan=0.0)[..., None] * valid)[..., 0]
            depth = torch.where(mask, summed / coverage.clamp(min=1e-12), torch.full_like(summed, float("nan")))
        if view.normals is not None:
            normals = F.normalize(area(torch.nan_to_num(view.normals) * valid), dim=-1)
    return replace(
        view,
        camera=cam.resized(w, h),
        image=image,
        depth=depth,
        normals=normals,
        supervision_mask=None if view.supervision_mask is None else mask,
    )
