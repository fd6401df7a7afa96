"""Random surfel scenes for the rasterizer tests, kept clear of the compositor's thresholds.

Every comparison between two implementations (or with finite differences) is only meaningful
away from the places where the output jumps: alpha at alpha_min, the low-pass switch, the
early stop and the median level. `clear_random_scene` redraws until no pair is within a
relative margin of any of them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import torch
from torch import Tensor

from g4splat.render import RasterConfig
from g4splat.render.projection import project_surfels
from g4splat.render.room_scene import room_surfels
from g4splat.render.torch_backend import enumerate_pairs, evaluate_pairs


@dataclass(frozen=True)
class Scene:
    means: Tensor
    quats: Tensor
    scales: Tensor
    opacities: Tensor
    colors: Tensor  # [N, 3] or [N, K, 3]
    features: Tensor | None
    background: Tensor | None
    sh_degree: int | None
    world_to_camera: Tensor
    K: Tensor
    width: int
    height: int

    def inputs(self) -> list[Tensor]:
        """The differentiable inputs, in rasterize_surfels order."""
        out = [self.means, self.quats, self.scales, self.opacities, self.colors]
        return out + ([self.features] if self.features is not None else [])

    def with_inputs(self, tensors: list[Tensor]) -> Scene:
        names = ["means", "quats", "scales", "opacities", "colors", "features"]
        return replace(self, **dict(zip(names, tensors, strict=False)))

    def to(self, dtype: torch.dtype) -> Scene:
        def cast(t: Tensor | None) -> Tensor | None:
            return None if t is None else t.to(dtype)

        return replace(
            self,
            means=cast(self.means),
            quats=cast(self.quats),
            scales=cast(self.scales),
            opacities=cast(self.opacities),
            colors=cast(self.colors),
            features=cast(self.features),
            background=cast(self.background),
            world_to_camera=cast(self.world_to_camera),
            K=cast(self.K),
        )


def random_rotation(gen: torch.Generator, angle_max: float) -> Tensor:
    axis = torch.randn(3, generator=gen, dtype=torch.float64)
    axis = axis / axis.norm()
    angle = (torch.rand(1, generator=gen, dtype=torch.float64) * 2 - 1) * angle_max
    skew = torch.tensor(
        [[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]], dtype=torch.float64
    )
    return torch.eye(3, dtype=torch.float64) + torch.sin(angle) * skew + (1 - torch.cos(angle)) * skew @ skew


def random_scene(
    seed: int,
    n: int,
    width: int,
    height: int,
    *,
    sh_degree: int | None = None,
    n_features: int = 0,
    background: bool = False,
    size_px: tuple[float, float] = (1.5, 6.0),
) -> Scene:
    """Surfels in front of a randomly posed camera, each a few pixels wide (float64)."""
    gen = torch.Generator().manual_seed(seed)
    f64 = torch.float64

    def rand(*shape: int) -> Tensor:
        return torch.rand(*shape, generator=gen, dtype=f64)

    focal = 0.9 * width
    K = torch.tensor([[focal, 0.0, (width - 1) / 2], [0.0, focal * 1.02, (height - 1) / 2], [0.0, 0.0, 1.0]], dtype=f64)
    z = 2.0 + 2.0 * rand(n)
    px = rand(n) * (width + 8) - 4
    py = rand(n) * (height + 8) - 4
    cam_points = torch.stack([(px - K[0, 2]) / K[0, 0] * z, (py - K[1, 2]) / K[1, 1] * z, z], dim=-1)
    R = random_rotation(gen, 0.5)
    t = torch.randn(3, generator=gen, dtype=f64) * 0.3
    w2c = torch.eye(4, dtype=f64)
    w2c[:3, :3], w2c[:3, 3] = R, t
    means = (cam_points - t) @ R  # world points: R^T (X_c - t)
    pixels = size_px[0] + (size_px[1] - size_px[0]) * rand(n, 2)
    scales = pixels * z[:, None] / focal
    quats = torch.randn(n, 4, generator=gen, dtype=f64)
    opacities = 0.1 + 0.85 * rand(n)
    if sh_degree is None:
        colors = 0.05 + 0.9 * rand(n, 3)
    else:
        colors = torch.randn(n, (sh_degree + 1) ** 2, 3, generator=gen, dtype=f64) * 0.3
    features = (rand(n, n_features) * 2 - 1) if n_features else None
    bg = (0.1 + 0.8 * rand(3)) if background else None
    return Scene(means, quats, scales, opacities, colors, features, bg, sh_degree, w2c, K, width, height)


def _pair_terms(scene: Scene, config: RasterConfig, near: float, dtype: torch.dtype, pairs=None):
    """(pairs, terms) of every pair at `dtype`; `pairs` reuses another precision's enumeration."""
    s = scene.to(dtype)
    with torch.no_grad():
        proj = project_surfels(
            s.means, s.quats, s.scales, s.opacities, s.world_to_camera, s.K, s.width, s.height,
            near=near, far=1e10, alpha_min=config.alpha_min, lowpass_radius_px=config.lowpass_radius_px,
        )  # fmt: skip
        if pairs is None:
            pairs = enumerate_pairs(proj.rects, proj.depths, s.width, s.height, dtype)
        else:
            pairs = replace(pairs, x=pairs.x.to(dtype), y=pairs.y.to(dtype))
        return pairs, evaluate_pairs(pairs, proj.means2d, proj.transforms, s.opacities, config, near)


def float32_alpha_error(scene: Scene, config: RasterConfig, near: float = 0.01) -> float:
    """Largest |raw alpha in float32 - in float64| over the scene's pairs.

    Any float32 backend is off by about this much on the worst pair, whatever its care: the
    error comes from the conditioning of the surfel (a grazing one's u, v are cross products of
    nearly parallel rows), not from the code. Seen: 3.1e-4 at seed 203703225, where the two
    backends' alpha differed by 2.6e-4 on one pixel while every threshold was far.
    """
    pairs, exact = _pair_terms(scene, config, near, torch.float64)
    if exact.raw_alpha.numel() == 0:
        return 0.0
    _, single = _pair_terms(scene, config, near, torch.float32, pairs)
    return float((single.raw_alpha.double() - exact.raw_alpha).abs().max())


def threshold_margins(scene: Scene, config: RasterConfig, near: float = 0.01) -> dict[str, float]:
    """Smallest relative distance of any pair to each discontinuity of the compositor."""
    _, terms = _pair_terms(scene, config, near, torch.float64)
    if terms.hit.numel() == 0:
        return {}

    def rel(values: Tensor, level: float) -> float:
        return float(((values - level).abs() / level).min()) if values.numel() else math.inf

    hit = terms.hit & terms.alive
    rho_gap = (terms.rho_3d - terms.rho_2d).abs() / (terms.rho_3d + terms.rho_2d).clamp_min(1e-12)
    near_rho = torch.minimum(terms.rho_3d, terms.rho_2d) < 40.0
    return {
        "alpha_min": rel(terms.raw_alpha, config.alpha_min),
        "alpha_max": rel(terms.raw_alpha, config.alpha_max),
        "low_pass_switch": float(rho_gap[near_rho].min()) if bool(near_rho.any()) else math.inf,
        "early_stop": rel(terms.transmittance_after[terms.hit], config.transmittance_min),
        "median_before": rel(terms.transmittance[hit], config.median_transmittance),
        "median_after": rel(terms.transmittance_after[hit], config.median_transmittance),
    }


ALPHA_MIN_MARGIN = 1e-4
"""The cut at alpha_min needs a wider margin than the others: a grazing surfel's u, v come from
cross products of nearly parallel rows, so float32 raw alpha near 1/255 can be off by about 1e-4
relative (seen: 8.5e-5, seed 896976342, where one backend kept a pair the other cut)."""

FLOAT32_ALPHA_ERROR_MAX = 2e-5
"""Largest float32 error of any pair's raw alpha a comparison scene may have: five times
below the image tolerance of the parity tests (1e-4), so they measure the backends and not
the conditioning of one surfel (`float32_alpha_error`)."""


def clear_scene(make: Callable[[int], Scene], seed: int, margin: float = 2e-5, config: RasterConfig | None = None) -> Scene:
    """`make(seed')` for derived seeds until every threshold margin exceeds `margin` (the
    alpha_min cut: `ALPHA_MIN_MARGIN`) and no pair's float32 alpha is off by more than
    `FLOAT32_ALPHA_ERROR_MAX`.

    2e-5 is well above the float32 differences between the backends (exp rounding, products
    against sums of logs: about 1e-6 relative) and far below any scale of the scene.
    """
    config = config or RasterConfig()
    for attempt in range(200):
        scene = make(seed + 7919 * attempt)
        margins = threshold_margins(scene, config)
        needed = {name: max(margin, ALPHA_MIN_MARGIN) if name == "alpha_min" else margin for name in margins}
        clear = margins and all(value > needed[name] for name, value in margins.items())
        if clear and float32_alpha_error(scene, config) <= FLOAT32_ALPHA_ERROR_MAX:
            return scene
    raise AssertionError(f"no scene clear of the thresholds after 200 draws from seed {seed}")


def clear_random_scene(seed: int, *args, margin: float = 2e-5, **kwargs) -> Scene:
    """`random_scene` kept clear of the thresholds (see `clear_scene`)."""
    return clear_scene(lambda s: random_scene(s, *args, **kwargs), seed, margin)


def room_scene(seed: int, n: int = 1500, width: int = 64, height: int = 48, sh_degree: int = 2) -> Scene:
    """`room_surfels` as a test Scene with SH colours (float32)."""
    room = room_surfels(n, width, height, seed=seed % 100_000)
    return Scene(
        room.means, room.quats, room.scales, room.opacities, room.sh, None, None, sh_degree,
        room.world_to_camera, room.K, room.width, room.height,
    )  # fmt: skip
