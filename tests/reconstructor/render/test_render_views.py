from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
import torch
from g4splat_shared.camera import Camera, intrinsics_from_fov

from g4splat.render.views import TrainView, resize_view


def camera(w: int = 8, h: int = 6) -> Camera:
    return Camera(K=intrinsics_from_fov(w, h, 60), width=w, height=h, world_to_camera=np.eye(4), name="a.png")


def test_train_view_checks_shapes():
    cam = camera()
    TrainView(cam, torch.zeros(6, 8, 3), torch.ones(6, 8), torch.zeros(6, 8, 3))
    with pytest.raises(ValueError, match="image"):
        TrainView(cam, torch.zeros(8, 6, 3))
    with pytest.raises(ValueError, match="depth"):
        TrainView(cam, torch.zeros(6, 8, 3), torch.ones(6, 7))
    with pytest.raises(ValueError, match="normals"):
        TrainView(cam, torch.zeros(6, 8, 3), None, torch.zeros(6, 8))
    with pytest.raises(ValueError, match="weight"):
        TrainView(cam, torch.zeros(6, 8, 3), weight=-1.0)


def test_resize_view_averages_colour_and_valid_depth_only():
    cam = camera()
    image = torch.rand(6, 8, 3, generator=torch.Generator().manual_seed(0))
    depth = torch.arange(48, dtype=torch.float32).reshape(6, 8) + 1.0
    depth[0:2, 0:2] = float("nan")  # a whole output pixel of holes
    depth[0, 2] = float("nan")  # one hole in the next output pixel
    normals = torch.zeros(6, 8, 3)
    normals[..., 2] = -1.0
    view = TrainView(cam, image, depth, normals, weight=0.01, name="a")
    small = resize_view(view, 2.0)
    assert (small.camera.width, small.camera.height) == (4, 3)
    assert math.isclose(small.camera.fx, cam.fx / 2)
    assert small.weight == 0.01 and small.name == "a"
    assert torch.allclose(small.image[1, 2], image[2:4, 4:6].reshape(-1, 3).mean(0), atol=1e-6)
    assert torch.isnan(small.depth[0, 0])
    assert math.isclose(float(small.depth[0, 1]), float(np.mean([depth[0, 3], depth[1, 2], depth[1, 3]])), rel_tol=1e-6)
    assert math.isclose(float(small.depth[2, 3]), float(depth[4:6, 6:8].mean()), rel_tol=1e-6)
    assert torch.allclose(small.normals[1:, :], torch.tensor([0.0, 0.0, -1.0]).expand(2, 4, 3))
    assert resize_view(view, 1.0) is view


def test_resize_view_carries_the_supervision_mask():
    cam = camera()
    mask = torch.ones(6, 8, dtype=torch.bool)
    mask[:2, :2] = False
    view = TrainView(cam, torch.zeros(6, 8, 3), torch.ones(6, 8), supervision_mask=mask)
    small = resize_view(view, 2.0)
    assert small.supervision_mask is not None
    assert not small.supervision_mask[0, 0] and small.supervision_mask[1:].all()
    assert torch.isnan(small.depth[0, 0]) and small.depth[0, 1] == 1.0


def test_train_config_imports_without_torch():
    code = "import sys, g4splat.train.config; assert 'torch' not in sys.modules, 'torch was imported'"
    subprocess.run([sys.executable, "-c", code], check=True)
