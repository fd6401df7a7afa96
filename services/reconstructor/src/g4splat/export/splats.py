"""Surfels as PLY: the native 2DGS layout and the standard 3DGS layout.

Both files hold one row per surfel with the attributes 3DGS writes, in its order:

- `x, y, z`: centre (scene world frame).
- `nx, ny, nz`: the surfel normal (third rotation column). 3DGS writes zeros here and its
  loaders ignore the columns; we fill them because for a surfel they mean something.
- `f_dc_0..2`: degree-0 SH coefficient per colour channel.
- `f_rest_0..44`: higher-order SH coefficients, channel-major as 3DGS writes them
  (`f_rest_0..14` red degrees 1-3, then green, then blue); zeros above the model's degree.
- `opacity`: the logit of opacity.
- `scale_0, scale_1` (2DGS) or `scale_0..2` (3DGS): log standard deviations along the
  rotation's columns.
- `rot_0..3`: unit rotation quaternion, w first.

A 3DGS viewer reads `splats_3dgs.ply` as Gaussians whose third axis (the normal) has the
standard deviation `FLAT_SCALE_EPS`, i.e. the same flat discs.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from g4splat_shared.camera import quaternion_to_rotation
from g4splat_shared.scene_io.ply import read_vertex_ply, write_vertex_ply

if TYPE_CHECKING:
    from g4splat.render.surfel_model import SurfelModel

MAX_SH_REST = 15
"""Higher-order SH coefficients per channel in the files (degree 3: 16 - 1)."""

FLAT_SCALE_EPS = 1e-7
"""Standard deviation (scene units) given to the normal axis in the 3DGS layout, so that
`scale_2 = log(FLAT_SCALE_EPS)`.

It must be positive (log 0 is -inf, which loaders reject) and thinner than anything a viewer
can resolve: 1e-7 m stays below a tenth of a pixel for a 2000 px focal length down to 2 mm from
the camera, under the 0.3 px screen-space dilation 3DGS renderers add. Its square (1e-14) is a
millionth of the squared tangent scale of a 0.1 mm surfel, and far less for the millimetre to
decimetre surfels of a room, so the covariance is the surfel's rank-2 one for any practical
purpose while staying invertible for renderers that need its inverse.
"""


@dataclass(frozen=True)
class SplatSet:
    """Surfel parameters as the files store them (raw, before activation).

    Attributes:
        means: [N, 3] centres.
        quats: [N, 4] unit quaternions, wxyz.
        log_scales: [N, 2] log tangent standard deviations.
        opacity_logits: [N] logit of opacity.
        sh_dc: [N, 3] degree-0 SH coefficients.
        sh_rest: [N, M, 3] higher-order coefficients, M = (degree + 1)^2 - 1 <= 15.
    """

    means: np.ndarray
    quats: np.ndarray
    log_scales: np.ndarray
    opacity_logits: np.ndarray
    sh_dc: np.ndarray
    sh_rest: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.means)
        expected = {
            "means": (n, 3),
            "quats": (n, 4),
            "log_scales": (n, 2),
            "opacity_logits": (n,),
            "sh_dc": (n, 3),
        }
        for name, shape in expected.items():
            value = np.asarray(getattr(self, name), dtype=np.float32)
            if value.shape != shape:
                raise ValueError(f"{name} must be {list(shape)}, got {list(value.shape)}")
            object.__setattr__(self, name, value)
        rest = np.asarray(self.sh_rest, dtype=np.float32).reshape(n, -1, 3)
        if rest.shape[1] > MAX_SH_REST:
            raise ValueError(f"sh_rest has {rest.shape[1]} coefficients per channel, at most {MAX_SH_REST}")
        object.__setattr__(self, "sh_rest", rest)
        quats = self.quats / np.linalg.norm(self.quats, axis=1, keepdims=True).clip(1e-12)
        object.__setattr__(self, "quats", quats.astype(np.float32))

    @property
    def count(self) -> int:
        return len(self.means)

    def normals(self) -> np.ndarray:
        """[N, 3] unit normals: the third rotation column."""
        if self.count == 0:
            return np.zeros((0, 3), dtype=np.float32)
        return quaternion_to_rotation(self.quats)[:, :, 2].astype(np.float32)


def splats_from_model(model: SurfelModel) -> SplatSet:
    """The raw parameters of a trained `g4splat.render.surfel_model.SurfelModel`."""

    def array(name: str) -> np.ndarray:
        return getattr(model, name).detach().cpu().numpy()

    return SplatSet(
        means=array("means"),
        quats=array("quats"),
        log_scales=array("log_scales"),
        opacity_logits=array("opacity_logits"),
        sh_dc=array("sh_dc")[:, 0, :],
        sh_rest=array("sh_rest"),
    )


def attribute_names(scales: int) -> list[str]:
    """Column names in file order for 2 (2DGS) or 3 (3DGS) scales."""
    names = ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"]
    names += [f"f_rest_{i}" for i in range(3 * MAX_SH_REST)]
    names += ["opacity"] + [f"scale_{i}" for i in range(scales)] + [f"rot_{i}" for i in range(4)]
    return names


def _columns(splats: SplatSet, log_scales: np.ndarray) -> dict[str, np.ndarray]:
    n = splats.count
    rest = np.zeros((n, MAX_SH_REST, 3), dtype=np.float32)
    rest[:, : splats.sh_rest.shape[1]] = splats.sh_rest
    rest_channel_major = rest.transpose(0, 2, 1).reshape(n, 3 * MAX_SH_REST)
    table = np.concatenate(
        [
            splats.means,
            splats.normals(),
            splats.sh_dc,
            rest_channel_major,
            splats.opacity_logits[:, None],
            log_scales,
            splats.quats,
        ],
        axis=1,
    ).astype(np.float32)
    names = attribute_names(log_scales.shape[1])
    return {name: np.ascontiguousarray(table[:, i]) for i, name in enumerate(names)}


def write_2dgs_ply(path: str | os.PathLike[str], splats: SplatSet) -> Path:
    """`splats.ply`: the native 2DGS layout (two scales), written atomically."""
    return write_vertex_ply(path, _columns(splats, splats.log_scales))


def write_3dgs_ply(path: str | os.PathLike[str], splats: SplatSet, eps: float = FLAT_SCALE_EPS) -> Path:
    """`splats_3dgs.ply`: the standard 3DGS layout, third scale = log(eps), written atomically."""
    if eps <= 0:
        raise ValueError(f"eps must be positive, got {eps}")
    third = np.full((splats.count, 1), np.log(eps), dtype=np.float32)
    return write_vertex_ply(path, _columns(splats, np.concatenate([splats.log_scales, third], axis=1)))


def read_splats_ply(path: str | os.PathLike[str]) -> SplatSet:
    """Read a file written by `write_2dgs_ply` or `write_3dgs_ply` (the third scale is dropped).

    Raises:
        ValueError: the columns are not one of the two layouts.
    """
    columns = read_vertex_ply(path)
    names = list(columns)
    if names not in (attribute_names(2), attribute_names(3)):
        raise ValueError(f"{path}: not a 2DGS or 3DGS splat PLY (columns {names[:12]}...)")
    n = len(columns["x"])

    def stack(keys: list[str]) -> np.ndarray:
        return np.stack([columns[k] for k in keys], axis=1) if keys else np.zeros((n, 0), np.float32)

    rest = stack([f"f_rest_{i}" for i in range(3 * MAX_SH_REST)]).reshape(n, 3, MAX_SH_REST)
    return SplatSet(
        means=stack(["x", "y", "z"]),
        quats=stack([f"rot_{i}" for i in range(4)]),
        log_scales=stack(["scale_0", "scale_1"]),
        opacity_logits=columns["opacity"],
        sh_dc=stack(["f_dc_0", "f_dc_1", "f_dc_2"]),
        sh_rest=rest.transpose(0, 2, 1),
    )
