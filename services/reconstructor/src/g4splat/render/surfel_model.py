"""The 2DGS surfel model: raw parameters and the activations that turn them into surfels.

A surfel is a flat elliptical Gaussian: centre `means`, orientation `quats` (wxyz), two
tangent scales `exp(log_scales)`, opacity `sigmoid(opacity_logits)` and view-dependent colour
as spherical-harmonics coefficients (`sh_dc` and `sh_rest`). Its tangent axes are the first two
columns of the rotation matrix and its normal the third, as in 2DGS.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

SH_C0 = 0.28209479177387814
"""Degree-0 real spherical harmonic, Y_0^0 = 1 / (2 sqrt(pi))."""


def rgb_to_sh_dc(rgb: Tensor) -> Tensor:
    """SH DC coefficient whose evaluation (plus the 0.5 offset of 3DGS renderers) gives `rgb`.

    Args:
        rgb: [..., 3] colours in [0, 1].
    Returns:
        [..., 3] DC coefficients.
    """
    return (rgb - 0.5) / SH_C0


def sh_dc_to_rgb(dc: Tensor) -> Tensor:
    """Inverse of `rgb_to_sh_dc`: [..., 3] -> [..., 3]."""
    return dc * SH_C0 + 0.5


def num_sh_coefficients(degree: int) -> int:
    """(degree + 1)^2 coefficients per colour channel."""
    return (degree + 1) ** 2


def quaternion_to_matrix(quats: Tensor) -> Tensor:
    """Rotation matrices of (not necessarily unit) quaternions.

    Args:
        quats: [N, 4] wxyz.
    Returns:
        [N, 3, 3] rotations; column k is the image of axis k.
    """
    w, x, y, z = nn.functional.normalize(quats, dim=-1).unbind(-1)
    rows = [
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ]  # fmt: skip
    return torch.stack(rows, dim=-1).reshape(quats.shape[:-1] + (3, 3))


def quaternion_from_z_to(normals: Tensor) -> Tensor:
    """Unit quaternions rotating the z axis onto each normal (the shortest such rotation).

    Args:
        normals: [N, 3] (normalised here).
    Returns:
        [N, 4] wxyz; normals pointing along -z get a half turn about x.
    """
    n = nn.functional.normalize(normals, dim=-1)
    # q = (1 + z.n, z x n) normalised, with z x n = (-n_y, n_x, 0).
    q = torch.stack([1.0 + n[:, 2], -n[:, 1], n[:, 0], torch.zeros_like(n[:, 0])], dim=-1)
    flipped = q[:, 0] < 1e-6
    q[flipped] = torch.tensor([0.0, 1.0, 0.0, 0.0], dtype=q.dtype, device=q.device)
    return nn.functional.normalize(q, dim=-1)


class SurfelModel(nn.Module):
    """The trainable surfels.

    Parameters (N surfels):
        means: [N, 3] world positions (metres when the scene scale is known).
        quats: [N, 4] wxyz, normalised in use.
        log_scales: [N, 2] log of the two tangent standard deviations.
        opacity_logits: [N] logit of opacity.
        sh_dc: [N, 1, 3] degree-0 SH coefficients.
        sh_rest: [N, K - 1, 3] higher-order coefficients, K = (max_sh_degree + 1)^2.

    `active_sh_degree` is the degree the renderer evaluates; training raises it step by step
    up to `max_sh_degree`. Densification swaps parameters for new ones (same names), so hold
    the model, not its tensors, across steps.
    """

    PARAMETER_NAMES = ("means", "quats", "log_scales", "opacity_logits", "sh_dc", "sh_rest")

    means: nn.Parameter
    quats: nn.Parameter
    log_scales: nn.Parameter
    opacity_logits: nn.Parameter
    sh_dc: nn.Parameter
    sh_rest: nn.Parameter

    def __init__(
        self,
        means: Tensor,
        quats: Tensor,
        log_scales: Tensor,
        opacity_logits: Tensor,
        sh_dc: Tensor,
        sh_rest: Tensor,
        *,
        max_sh_degree: int = 3,
        active_sh_degree: int = 0,
    ) -> None:
        super().__init__()
        n = means.shape[0]
        k = num_sh_coefficients(max_sh_degree)
        expected = {
            "means": (n, 3),
            "quats": (n, 4),
            "log_scales": (n, 2),
            "opacity_logits": (n,),
            "sh_dc": (n, 1, 3),
            "sh_rest": (n, k - 1, 3),
        }
        given = dict(zip(self.PARAMETER_NAMES, (means, quats, log_scales, opacity_logits, sh_dc, sh_rest)))
        for name, shape in expected.items():
            if tuple(given[name].shape) != shape:
                raise ValueError(f"{name} must be {list(shape)}, got {list(given[name].shape)}")
        if not 0 <= active_sh_degree <= max_sh_degree <= 3:
            raise ValueError(f"need 0 <= active ({active_sh_degree}) <= max ({max_sh_degree}) <= 3")
        for name in self.PARAMETER_NAMES:
            self.set_parameter(name, given[name])
        self.max_sh_degree = max_sh_degree
        self.active_sh_degree = active_sh_degree

    def set_parameter(self, name: str, value: Tensor) -> nn.Parameter:
        """Replace parameter `name` by a fresh leaf holding `value` (detached, float32)."""
        if name not in self.PARAMETER_NAMES:
            raise KeyError(name)
        param = nn.Parameter(value.detach().to(torch.float32).contiguous(), requires_grad=True)
        setattr(self, name, param)
        return param

    @property
    def num_surfels(self) -> int:
        return int(self.means.shape[0])

    @property
    def scales(self) -> Tensor:
        """[N, 2] positive tangent scales."""
        return torch.exp(self.log_scales)

    @property
    def opacities(self) -> Tensor:
        """[N] opacities in (0, 1)."""
        return torch.sigmoid(self.opacity_logits)

    @property
    def unit_quats(self) -> Tensor:
        """[N, 4] normalised wxyz quaternions."""
        return nn.functional.normalize(self.quats, dim=-1)

    @property
    def sh(self) -> Tensor:
        """[N, K, 3] all SH coefficients (DC first)."""
        return torch.cat([self.sh_dc, self.sh_rest], dim=1)

    def normals(self) -> Tensor:
        """[N, 3] world-space surfel normals (third rotation column; sign is arbitrary)."""
        return quaternion_to_matrix(self.quats)[:, :, 2]

    def step_sh_degree(self) -> None:
        """Raise the active SH degree by one, up to `max_sh_degree`."""
        self.active_sh_degree = min(self.active_sh_degree + 1, self.max_sh_degree)

    def to_state(self) -> dict[str, object]:
        """Plain tensors and ints, the checkpoint payload (detached CPU copies)."""
        state: dict[str, object] = {
            name: getattr(self, name).detach().cpu().clone() for name in self.PARAMETER_NAMES
        }
        state["max_sh_degree"] = self.max_sh_degree
        state["active_sh_degree"] = self.active_sh_degree
        return state

    @classmethod
    def from_state(cls, state: dict[str, object]) -> SurfelModel:
        """Inverse of `to_state`."""
        tensors = {name: state[name] for name in cls.PARAMETER_NAMES}
        return cls(
            **tensors,  # type: ignore[arg-type]
            max_sh_degree=int(state["max_sh_degree"]),  # type: ignore[arg-type]
            active_sh_degree=int(state["active_sh_degree"]),  # type: ignore[arg-type]
        )
