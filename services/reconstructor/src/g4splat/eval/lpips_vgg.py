"""LPIPS-VGG (Zhang et al., CVPR 2018, v0.1) in plain torch, with its VGG16 written out here.

The network matches `lpips.LPIPS(net="vgg")` and 3DGS's `lpipsPyTorch`: VGG16 `features`
(torchvision layout, so torchvision state_dicts load as they are), activations taken after
relu1_2, relu2_2, relu3_3, relu4_3 and relu5_3, each unit-normalised over channels
(eps 1e-10), squared differences weighted by the learned 1x1 linear layers, averaged over
space and summed over the five layers. Inputs first go through LPIPS's channel shift and scale.

Weights are read from a folder (`<weights_dir>/lpips_vgg/`) holding
- the VGG16 weights: `vgg16_features.pth` (a state_dict of `features`, keys `0.weight` ...) or
  torchvision's `vgg16-397923af.pth` (whole-model keys `features.0.weight` ..., the classifier
  is ignored);
- the linear layers: LPIPS's `vgg.pth` (keys `lin0.model.1.weight` ...), or the same tensors
  under lpipsPyTorch's names (`0.1.weight` ...).
Nothing is downloaded.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from g4splat.eval.config import LpipsInputRange

VGG_FILENAMES = ("vgg16_features.pth", "vgg16-397923af.pth")
LINEAR_FILENAMES = ("vgg.pth",)

# VGG16 configuration "D": conv widths, "M" = 2x2 max pool.
_VGG16_LAYOUT = (64, 64, "M", 128, 128, "M", 256, 256, 256, "M", 512, 512, 512, "M", 512, 512, 512)
# Indices in `features` of the ReLUs LPIPS taps (relu1_2, relu2_2, relu3_3, relu4_3, relu5_3).
_TAPPED_RELUS = (3, 8, 15, 22, 29)
_TAPPED_CHANNELS = (64, 128, 256, 512, 512)
_SHIFT = (-0.030, -0.088, -0.188)
_SCALE = (0.458, 0.448, 0.450)
_EPS = 1e-10


class LpipsWeightsMissing(FileNotFoundError):
    """The LPIPS-VGG weight files are not in the configured folder."""


@dataclass(frozen=True)
class LpipsWeightFiles:
    """The two files LPIPS-VGG is built from."""

    vgg: Path
    linear: Path


def vgg16_features() -> nn.Sequential:
    """VGG16's convolutional trunk with torchvision's module indices (0 .. 29; the last pool
    is left out since LPIPS stops at relu5_3)."""
    layers: list[nn.Module] = []
    channels = 3
    for item in _VGG16_LAYOUT:
        if item == "M":
            layers.append(nn.MaxPool2d(kernel_size=2, stride=2))
        else:
            layers.append(nn.Conv2d(channels, int(item), kernel_size=3, padding=1))
            layers.append(nn.ReLU(inplace=False))
            channels = int(item)
    return nn.Sequential(*layers)


class LpipsVGG(nn.Module):
    """LPIPS v0.1 distance with a VGG16 trunk; random weights until loaded."""

    def __init__(self) -> None:
        super().__init__()
        self.features = vgg16_features()
        self.lin = nn.ModuleList(
            nn.Conv2d(c, 1, kernel_size=1, bias=False) for c in _TAPPED_CHANNELS
        )
        self.register_buffer("shift", torch.tensor(_SHIFT).view(1, 3, 1, 1))
        self.register_buffer("scale", torch.tensor(_SCALE).view(1, 3, 1, 1))
        self.requires_grad_(False)
        self.eval()

    def taps(self, x: torch.Tensor) -> list[torch.Tensor]:
        """Channel-normalised activations at the five tapped ReLUs; x is [B, 3, H, W]."""
        x = (x - self.shift) / self.scale
        out = []
        for index, layer in enumerate(self.features):
            x = layer(x)
            if index in _TAPPED_RELUS:
                norm = torch.sqrt((x**2).sum(dim=1, keepdim=True))
                out.append(x / (norm + _EPS))
                if index == _TAPPED_RELUS[-1]:
                    break
        return out

    def forward(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """LPIPS distance.

        Args:
            x, y: [B, 3, H, W] images in the range LPIPS expects (see `lpips_distance`).
        Returns:
            [B] distances (0 for identical inputs).
        """
        total = torch.zeros(x.shape[0], dtype=x.dtype, device=x.device)
        for fx, fy, lin in zip(self.taps(x), self.taps(y), self.lin, strict=True):
            total = total + lin((fx - fy) ** 2).mean(dim=(1, 2, 3))
        return total


def find_lpips_weights(folder: str | Path) -> LpipsWeightFiles:
    """The weight files inside `folder`; raises LpipsWeightsMissing naming what is missing."""
    folder = Path(folder)
    vgg = next((folder / n for n in VGG_FILENAMES if (folder / n).is_file()), None)
    linear = next((folder / n for n in LINEAR_FILENAMES if (folder / n).is_file()), None)
    if vgg is None or linear is None:
        wanted = []
        if vgg is None:
            wanted.append(" or ".join(VGG_FILENAMES))
        if linear is None:
            wanted.append(" or ".join(LINEAR_FILENAMES))
        raise LpipsWeightsMissing(f"LPIPS weights not found at {folder} (need {'; '.join(wanted)})")
    return LpipsWeightFiles(vgg=vgg, linear=linear)


def _vgg_state(raw: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    if any(k.startswith("features.") for k in raw):
        return {k.removeprefix("features."): v for k, v in raw.items() if k.startswith("features.")}
    return dict(raw)


def _linear_state(raw: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    state = {}
    for k in range(len(_TAPPED_CHANNELS)):
        for name in (f"lin{k}.model.1.weight", f"{k}.1.weight"):
            if name in raw:
                state[f"{k}.weight"] = raw[name]
                break
    return state


def load_lpips_vgg(folder: str | Path) -> LpipsVGG:
    """Build LPIPS-VGG from the weight files in `folder`.

    Raises:
        LpipsWeightsMissing: a file is missing.
        ValueError: a file does not hold the expected tensors.
    """
    files = find_lpips_weights(folder)
    model = LpipsVGG()
    for path, module, convert in (
        (files.vgg, model.features, _vgg_state),
        (files.linear, model.lin, _linear_state),
    ):
        raw = torch.load(path, map_location="cpu", weights_only=True)
        try:
            module.load_state_dict(convert(raw), strict=True)
        except RuntimeError as exc:
            raise ValueError(f"{path} does not hold LPIPS-VGG weights: {exc}") from exc
    return model


def _to_batch(image: np.ndarray, input_range: LpipsInputRange) -> torch.Tensor:
    tensor = torch.from_numpy(np.ascontiguousarray(image, dtype=np.float32)).permute(2, 0, 1)[None]
    return tensor * 2.0 - 1.0 if input_range is LpipsInputRange.SIGNED else tensor


def lpips_distance(
    model: LpipsVGG,
    pred: np.ndarray,
    gt: np.ndarray,
    input_range: LpipsInputRange = LpipsInputRange.UNIT,
) -> float:
    """LPIPS-VGG between two RGB images.

    Args:
        model: a loaded `LpipsVGG`.
        pred, gt: [H, W, 3] RGB in [0, 1], same size.
        input_range: UNIT feeds [0, 1] as the 3DGS/2DGS/G4Splat scripts do; SIGNED maps to
            [-1, 1] first, as the official package expects.
    Returns:
        The distance, >= 0 for non-negative linear weights (as LPIPS's are).
    """
    if pred.shape != gt.shape or pred.ndim != 3 or pred.shape[2] != 3:
        raise ValueError(f"need two [H, W, 3] images of equal size, got {pred.shape}, {gt.shape}")
    with torch.inference_mode():
        return float(model(_to_batch(pred, input_range), _to_batch(gt, input_range))[0])
