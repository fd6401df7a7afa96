"""The result of rasterizing surfels into one view."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import torch
from torch import Tensor


class ScreenGradScale(str, Enum):
    """Units of `RasterOutput.densification_signal`.

    PIXELS: dL/d(shift in pixels).
    NDC: dL/d(shift in normalised device coordinates), i.e. pixels times (W/2, H/2) (3DGS).
    REFERENCE_2DGS: pixels times (W, H), what the released 2DGS code compares with its
        densification threshold (`densify_grad_threshold` = 0.0002).
    """

    PIXELS = "pixels"
    NDC = "ndc"
    REFERENCE_2DGS = "reference_2dgs"


@dataclass(frozen=True)
class RasterOutput:
    """Everything one view of the surfels renders (see `semantics.md` for each formula).

    Attributes:
        rgb: [H, W, 3] composited colour plus background * (1 - alpha).
        alpha: [H, W, 1] accumulated opacity.
        depth_expected: [H, W, 1] sum(w z) / max(alpha, eps), camera z.
        depth_median: [H, W, 1] depth where transmittance first drops to <= 0.5, else 0.
        normals_camera: [H, W, 3] sum(w n), camera frame, not normalised.
        normals_world: [H, W, 3] the same in the world frame.
        normals_from_depth: [H, W, 3] unit camera-frame normals of depth_expected, 0 on the border.
        distortion: [H, W, 1] sum_{i<j} w_i w_j (z_i - z_j)^2 (2DGS code's squared form).
        features: [H, W, F] composited features, or None.
        radii: [N] int32 screen radius in pixels, 0 where culled.
        means2d: [N, 2] projected centres, pixels.
        screen_offset: [N, 2] zeros whose gradient, after backward, is the densification signal
            (None when rendered without grad).
        image_size: (width, height).
    """

    rgb: Tensor
    alpha: Tensor
    depth_expected: Tensor
    depth_median: Tensor
    normals_camera: Tensor
    normals_world: Tensor
    normals_from_depth: Tensor
    distortion: Tensor
    features: Tensor | None
    radii: Tensor
    means2d: Tensor
    screen_offset: Tensor | None = field(default=None, repr=False)
    image_size: tuple[int, int] = (0, 0)

    def densification_signal(self, scale: ScreenGradScale | str = ScreenGradScale.PIXELS) -> Tensor:
        """[N] |dL / d screen shift| per surfel, valid after `loss.backward()`; zeros before.

        The shift moves the surfel's image at fixed depth (see `semantics.md`); `scale` picks
        the units (pixels by default).
        """
        n = self.radii.shape[0]
        grad = None if self.screen_offset is None else self.screen_offset.grad
        if grad is None:
            return torch.zeros(n, dtype=self.means2d.dtype, device=self.means2d.device)
        width, height = self.image_size
        factor = {
            ScreenGradScale.PIXELS: (1.0, 1.0),
            ScreenGradScale.NDC: (width / 2.0, height / 2.0),
            ScreenGradScale.REFERENCE_2DGS: (float(width), float(height)),
        }[ScreenGradScale(scale)]
        scaled = grad.reshape(n, 2) * grad.new_tensor(factor)
        return scaled.norm(dim=-1)
