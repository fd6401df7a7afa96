"""Real spherical harmonics up to degree 3, in the basis and sign convention of 3DGS."""

from __future__ import annotations

import torch
from torch import Tensor

MAX_SH_DEGREE = 3

_C0 = 0.28209479177387814
_C1 = 0.4886025119029199
_C2 = (1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792, 0.5462742152960396)
_C3 = (
    -0.5900435899266435,
    2.890611442640554,
    -0.4570457994644658,
    0.3731763325901154,
    -0.4570457994644658,
    1.445305721320277,
    -0.5900435899266435,
)


def num_sh_bases(degree: int) -> int:
    """(degree + 1)^2: coefficients per colour channel."""
    return (degree + 1) ** 2


def sh_basis(dirs: Tensor, degree: int) -> Tensor:
    """The SH basis functions evaluated at unit directions.

    Args:
        dirs: [N, 3] unit vectors.
        degree: 0..3.
    Returns:
        [N, (degree + 1)^2] basis values, band by band (l = 0, then l = 1 m = -1..1, ...).
    """
    if not 0 <= degree <= MAX_SH_DEGREE:
        raise ValueError(f"SH degree must be in 0..{MAX_SH_DEGREE}, got {degree}")
    x, y, z = dirs.unbind(-1)
    out = [torch.full_like(x, _C0)]
    if degree >= 1:
        out += [-_C1 * y, _C1 * z, -_C1 * x]
    if degree >= 2:
        xx, yy, zz = x * x, y * y, z * z
        out += [
            _C2[0] * x * y,
            _C2[1] * y * z,
            _C2[2] * (2.0 * zz - xx - yy),
            _C2[3] * x * z,
            _C2[4] * (xx - yy),
        ]
    if degree >= 3:
        out += [
            _C3[0] * y * (3.0 * xx - yy),
            _C3[1] * x * y * z,
            _C3[2] * y * (4.0 * zz - xx - yy),
            _C3[3] * z * (2.0 * zz - 3.0 * xx - 3.0 * yy),
            _C3[4] * x * (4.0 * zz - xx - yy),
            _C3[5] * z * (xx - yy),
            _C3[6] * x * (xx - 3.0 * yy),
        ]
    return torch.stack(out, dim=-1)


def sh_to_rgb(coeffs: Tensor, dirs: Tensor, degree: int) -> Tensor:
    """View-dependent colour from SH coefficients, 3DGS style: max(SH(dir) + 0.5, 0).

    Args:
        coeffs: [N, K, 3] coefficients with K >= (degree + 1)^2; bands above `degree` are ignored.
        dirs: [N, 3] directions from the camera centre to the surfel (need not be unit).
        degree: active degree, 0..3.
    Returns:
        [N, 3] RGB, non-negative (not clamped above: 3DGS leaves that to the loss).
    """
    k = num_sh_bases(degree)
    if coeffs.dim() != 3 or coeffs.shape[-1] != 3 or coeffs.shape[1] < k:
        raise ValueError(f"SH coefficients must be [N, >={k}, 3] for degree {degree}, got {tuple(coeffs.shape)}")
    unit = dirs / dirs.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    basis = sh_basis(unit, degree)
    rgb = torch.einsum("nk,nkc->nc", basis, coeffs[:, :k])
    return (rgb + 0.5).clamp_min(0.0)
