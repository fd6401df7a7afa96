from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from g4splat.eval.config import LpipsInputRange
from g4splat.eval.lpips_vgg import (
    LpipsVGG,
    LpipsWeightsMissing,
    find_lpips_weights,
    load_lpips_vgg,
    lpips_distance,
)


def save_random_weights(folder, seed: int = 0, torchvision_names: bool = False) -> LpipsVGG:
    """Random VGG16 and (non-negative, like LPIPS's) linear weights in the released layouts."""
    torch.manual_seed(seed)
    model = LpipsVGG()
    for lin in model.lin:
        lin.weight.data.abs_()
    folder.mkdir(parents=True, exist_ok=True)
    if torchvision_names:
        whole = {f"features.{k}": v for k, v in model.features.state_dict().items()}
        whole["classifier.0.weight"] = torch.zeros(2, 2)
        torch.save(whole, folder / "vgg16-397923af.pth")
    else:
        torch.save(model.features.state_dict(), folder / "vgg16_features.pth")
    torch.save(
        {f"lin{k}.model.1.weight": lin.weight for k, lin in enumerate(model.lin)},
        folder / "vgg.pth",
    )
    return model


def smooth_image(seed: int, shape=(48, 64, 3)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0 : shape[0], 0 : shape[1]] / 10.0
    return np.stack(
        [0.5 + 0.3 * np.sin(x * rng.uniform(0.5, 2) + y * rng.uniform(0.5, 2)) for _ in range(3)],
        axis=-1,
    )


@pytest.fixture(scope="module")
def weights_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("weights") / "lpips_vgg"
    save_random_weights(folder)
    return folder


def test_loaded_weights_are_the_saved_ones(tmp_path):
    saved = save_random_weights(tmp_path / "w", seed=4)
    loaded = load_lpips_vgg(tmp_path / "w")
    for a, b in zip(saved.state_dict().values(), loaded.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_torchvision_whole_model_file_loads(tmp_path):
    saved = save_random_weights(tmp_path / "w", seed=5, torchvision_names=True)
    loaded = load_lpips_vgg(tmp_path / "w")
    torch.testing.assert_close(saved.features[28].weight, loaded.features[28].weight)


def test_identical_images_are_at_distance_zero(weights_dir):
    model = load_lpips_vgg(weights_dir)
    image = smooth_image(0)
    assert lpips_distance(model, image, image) == 0.0


@pytest.mark.parametrize("input_range", list(LpipsInputRange))
def test_distance_is_finite_non_negative_and_grows_with_noise(weights_dir, input_range):
    model = load_lpips_vgg(weights_dir)
    gt = smooth_image(1)
    rng = np.random.default_rng(1)
    values = [
        lpips_distance(model, np.clip(gt + rng.normal(0, s, gt.shape), 0, 1), gt, input_range)
        for s in (0.02, 0.1, 0.4)
    ]
    assert all(math.isfinite(v) and v >= 0 for v in values)
    assert 0 < values[0] < values[1] < values[2]


def test_missing_files_name_the_folder(tmp_path):
    with pytest.raises(LpipsWeightsMissing, match="LPIPS weights not found at .*vgg16_features"):
        find_lpips_weights(tmp_path)


def test_wrong_tensors_are_rejected(tmp_path):
    save_random_weights(tmp_path)
    torch.save({"lin0.model.1.weight": torch.zeros(1, 3, 1, 1)}, tmp_path / "vgg.pth")
    with pytest.raises(ValueError, match="does not hold LPIPS-VGG weights"):
        load_lpips_vgg(tmp_path)


def test_vgg16_trunk_has_torchvision_layout():
    model = LpipsVGG()
    convs = [i for i, layer in enumerate(model.features) if isinstance(layer, torch.nn.Conv2d)]
    assert convs == [0, 2, 5, 7, 10, 12, 14, 17, 19, 21, 24, 26, 28]
    assert sum(p.numel() for p in model.features.parameters()) == 14_714_688
