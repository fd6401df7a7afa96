"""SEVA's camera conditioning: the reference's normalisation, then Plücker rays per latent pixel.

Cameras are OpenCV camera-to-world [4, 4] and intrinsics normalised by the image size
(fx / W, cx / W, fy / H, cy / H), so they hold at any resolution.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F


@dataclass(frozen=True)
class NormalisedCameras:
    """Attributes:
    c2w: [T, 4, 4] camera-to-world after centring and scaling.
    rays: [T, 6, h, w] Plücker coordinates (unit direction, moment) in the first frame's axes.
    """

    c2w: torch.Tensor
    rays: torch.Tensor


def normalise_cameras(c2w: torch.Tensor, all_c2w: torch.Tensor, camera_scale: float) -> torch.Tensor:
    """Centre and scale one forward's cameras as the reference does.

    The centre is the mean position of all the request's cameras (`all_c2w`), leaving out those
    more than 10x the 97th-percentile distance from the median; then every translation is
    scaled so the forward's first camera lies `camera_scale` from the centre (unscaled times
    `camera_scale` when that camera sits at the centre).

    Args:
        c2w: [T, 4, 4] the forward's cameras.
        all_c2w: [N, 4, 4] every camera of the request (inputs and targets).
    Returns:
        [T, 4, 4] float32.
    """
    c2w = c2w.float().clone()
    positions = all_c2w[:, :3, 3].float()
    to_median = torch.linalg.norm(positions - positions.median(dim=0, keepdim=True).values, dim=-1)
    keep = to_median <= torch.clamp(torch.quantile(to_median, 0.97) * 10, max=1e6)
    c2w[:, :3, 3] -= positions[keep].mean(dim=0, keepdim=True)
    first = torch.linalg.norm(c2w[0, :3, 3])
    factor = camera_scale if torch.isclose(first, torch.zeros(()), atol=1e-5) else camera_scale / first
    c2w[:, :3, 3] *= factor
    return c2w


def plucker_rays(c2w: torch.Tensor, K_normalised: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """Plücker rays through the pixel centres of an [height, width] grid, in frame 0's axes.

    Args:
        c2w: [T, 4, 4] camera-to-world.
        K_normalised: [T, 3, 3] intrinsics divided by the image size (row 0 by W, row 1 by H).
    Returns:
        [T, 6, height, width]: unit ray direction d, then the moment o x d, o the camera centre.
    """
    to_first = torch.linalg.inv(c2w[0])[None] @ c2w
    K = K_normalised.float().clone()
    K[:, 0] *= width
    K[:, 1] *= height
    v, u = torch.meshgrid(
        torch.arange(height, dtype=torch.float32) + 0.5, torch.arange(width, dtype=torch.float32) + 0.5, indexing="ij"
    )
    pixels = torch.stack([u, v, torch.ones_like(u)], dim=-1).reshape(-1, 3).to(c2w.device)
    directions_cam = pixels[None] @ torch.linalg.inv(K).transpose(-1, -2)
    directions = F.normalize(directions_cam @ to_first[:, :3, :3].transpose(-1, -2), dim=-1)
    origins = to_first[:, None, :3, 3].expand_as(directions)
    rays = torch.cat([directions, torch.cross(origins, directions, dim=-1)], dim=-1)
    return rays.transpose(1, 2).reshape(c2w.shape[0], 6, height, width)


def camera_conditioning(
    c2w: torch.Tensor, K_normalised: torch.Tensor, all_c2w: torch.Tensor, camera_scale: float, height: int, width: int
) -> NormalisedCameras:
    """`normalise_cameras` then `plucker_rays` at the latent size [height, width]."""
    normalised = normalise_cameras(c2w, all_c2w, camera_scale)
    return NormalisedCameras(c2w=normalised, rays=plucker_rays(normalised, K_normalised, height, width))
