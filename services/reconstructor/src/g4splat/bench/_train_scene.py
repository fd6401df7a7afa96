"""Synthetic inputs of `bench train`: the furnished room of `render.room_scene`, rendered as targets.

The targets (image, depth, normals) are a render of `room_surfels(seed)`; the model to train
is the same room drawn with another seed (other jitter, sizes, colours and opacities), so the
losses start away from their optimum, as in training, while the surfels cover the same
surfaces with the same density.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at
from torch import Tensor

from g4splat.render import RasterConfig, rasterize_surfels
from g4splat.render.room_scene import SurfelScene, room_surfels
from g4splat.render.surfel_model import SurfelModel, rgb_to_sh_dc
from g4splat.render.views import TrainView

_MIN_ALPHA = 0.5
"""Target pixels less opaque than this carry no depth (NaN), like holes of a depth prior."""


@dataclass(frozen=True)
class Target:
    """One rendered view of the room. image: [H, W, 3]; depth: [H, W] (NaN in holes);
    normals: [H, W, 3] camera-frame unit normals (0 in holes)."""

    camera: Camera
    image: Tensor
    depth: Tensor
    normals: Tensor


def render_target(scene: SurfelScene, world_to_camera: np.ndarray, width: int, height: int, name: str) -> Target:
    """`scene` seen through a 70-degree camera at `world_to_camera` [4, 4], rendered natively."""
    K = intrinsics_from_fov(width, height, 70.0)
    with torch.no_grad():
        out = rasterize_surfels(
            scene.means, scene.quats, scene.scales, scene.opacities, scene.sh,
            torch.as_tensor(world_to_camera, dtype=torch.float32), torch.as_tensor(K, dtype=torch.float32),
            width, height, sh_degree=3, backend="cpu", config=RasterConfig(),
        )  # fmt: skip
    solid = out.alpha[..., 0] >= _MIN_ALPHA
    depth = torch.where(solid, out.depth_expected[..., 0], torch.full_like(solid, float("nan"), dtype=torch.float32))
    normals = torch.nn.functional.normalize(out.normals_camera, dim=-1) * solid[..., None]
    camera = Camera(K, width, height, world_to_camera, name=name)
    return Target(camera=camera, image=out.rgb.clamp(0.0, 1.0), depth=depth, normals=normals)


def main_target(width: int, height: int, count: int, seed: int) -> Target:
    """The room's own camera (the one `bench raster` renders) at width x height."""
    scene = room_surfels(count, width, height, seed=seed)
    return render_target(scene, scene.world_to_camera.double().numpy(), width, height, "room.png")


def train_view(target: Target, *, structure: bool, weight: float = 1.0, given_normals: bool = False) -> TrainView:
    """`target` as a training view: RGB only, or with depth (and its normals when `given_normals`,
    as generated views carry them)."""
    return TrainView(
        camera=target.camera,
        image=target.image,
        depth=target.depth if structure else None,
        normals=target.normals if given_normals else None,
        weight=weight,
        name=target.camera.name,
    )


def model_to_train(count: int, width: int, height: int, seed: int, sh_degree: int) -> SurfelModel:
    """The room's surfels drawn with `seed + 1`, at full SH degree (most of training runs there)."""
    scene = room_surfels(count, width, height, seed=seed + 1)
    k = (sh_degree + 1) ** 2
    return SurfelModel(
        means=scene.means,
        quats=scene.quats,
        log_scales=scene.scales.log(),
        opacity_logits=torch.logit(scene.opacities),
        sh_dc=rgb_to_sh_dc(scene.colors)[:, None, :],
        sh_rest=scene.sh[:, 1:k],
        max_sh_degree=sh_degree,
        active_sh_degree=sh_degree,
    )


def chart_cameras(views: int) -> list[np.ndarray]:
    """`views` world-to-camera [4, 4] along the room's near wall, all looking at its far half."""
    out = []
    for t in np.linspace(0.0, 1.0, views):
        eye = np.array([0.6 + 2.6 * t, 0.5 + 0.3 * np.sin(np.pi * t), 1.4 + 0.2 * t])
        target = np.array([2.0 + 1.5 * (t - 0.5), 4.2, 0.9])
        out.append(look_at(eye, target, np.array([0.0, 0.0, 1.0])))
    return out


def chart_targets(views: int, width: int, height: int, count: int, seed: int) -> list[Target]:
    """The room (`count` surfels) rendered from `chart_cameras` at width x height."""
    scene = room_surfels(count, width, height, seed=seed)
    return [render_target(scene, w2c, width, height, f"chart{i}.png") for i, w2c in enumerate(chart_cameras(views))]


def sparse_points(target: Target, count: int, generator: torch.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(uv [M, 2], depth [M]) of up to `count` random valid pixels, depth with 1 % noise (as SfM)."""
    valid = torch.nonzero(torch.isfinite(target.depth))
    pick = valid[torch.randperm(len(valid), generator=generator)[:count]]
    z = target.depth[pick[:, 0], pick[:, 1]]
    z = z * (1.0 + 0.01 * torch.randn(len(z), generator=generator))
    uv = pick.flip(1).float()
    return uv.numpy(), z.numpy()
