"""Adam over the surfel parameters with the 2DGS/3DGS learning rates, and the scene extent."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch

from g4splat.render.surfel_model import SurfelModel
from g4splat.train.config import TrainConfig


def scene_extent(camera_centers: np.ndarray, *, margin: float = 1.1, points: np.ndarray | None = None) -> float:
    """3DGS scene extent: margin x the largest distance of a camera centre from their mean.

    Args:
        camera_centers: [C, 3] world camera centres.
        margin: (3DGS: 1.1).
        points: [N, 3] scene points, used when the cameras (almost) coincide, e.g. a single
            view: then margin x the largest distance of a point from the cameras' mean.
    Returns:
        a positive float; 1.0 when neither cameras nor points give a scale.
    """
    centers = np.asarray(camera_centers, dtype=np.float64).reshape(-1, 3)
    mean = centers.mean(axis=0)
    radius = float(np.max(np.linalg.norm(centers - mean, axis=1)))
    if radius <= 1e-9 and points is not None and len(points):
        radius = float(np.max(np.linalg.norm(np.asarray(points, dtype=np.float64) - mean, axis=1)))
    if radius <= 1e-9:
        return 1.0
    return margin * radius


def exponential_lr(step: int, lr_init: float, lr_final: float, max_steps: int) -> float:
    """Log-linear interpolation from `lr_init` (step 0) to `lr_final` (step >= max_steps).

    (3DGS `get_expon_lr_func` with no delay.)
    """
    t = min(max(step / max(max_steps, 1), 0.0), 1.0)
    return math.exp(math.log(lr_init) * (1.0 - t) + math.log(lr_final) * t)


class SurfelOptimizer:
    """One Adam with a parameter group per surfel parameter, named after it.

    The groups' parameters are the model's current tensors; densification replaces them
    through `densify.replace_parameters`, which keeps Adam's moments aligned with the surfels.
    """

    def __init__(self, model: SurfelModel, config: TrainConfig, extent: float) -> None:
        self.model = model
        self.config = config
        self.extent = extent
        rates = {
            "means": config.position_lr_init * extent,
            "sh_dc": config.feature_lr,
            "sh_rest": config.feature_lr / config.sh_rest_lr_divisor,
            "opacity_logits": config.opacity_lr,
            "log_scales": config.scaling_lr,
            "quats": config.rotation_lr,
        }
        groups = [{"params": [getattr(model, name)], "lr": lr, "name": name} for name, lr in rates.items()]
        self.adam = torch.optim.Adam(groups, lr=0.0, eps=config.adam_eps)

    def group(self, name: str) -> dict:
        for group in self.adam.param_groups:
            if group["name"] == name:
                return group
        raise KeyError(name)

    def position_lr(self, step: int) -> float:
        """Position learning rate at `step` (already multiplied by the extent)."""
        c = self.config
        return exponential_lr(step, c.position_lr_init * self.extent, c.position_lr_final * self.extent, c.iterations)

    def set_step(self, step: int) -> None:
        """Apply the learning-rate schedule for `step`."""
        self.group("means")["lr"] = self.position_lr(step)

    def step(self) -> None:
        self.adam.step()

    def zero_grad(self) -> None:
        self.adam.zero_grad(set_to_none=True)

    def state_of(self, name: str) -> dict:
        """Adam's state (exp_avg, exp_avg_sq, step) of parameter `name`; empty before a step."""
        return self.adam.state.get(self.group(name)["params"][0], {})

    def names(self) -> Sequence[str]:
        return [group["name"] for group in self.adam.param_groups]
