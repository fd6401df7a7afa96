"""TSDF fusion of depth maps into a triangle mesh (Open3D's ScalableTSDFVolume).

Pinned to open3d==0.19.0: 0.20's ScalableTSDFVolume returns empty meshes on our machines, which
`tests/reconstructor/mesh/test_tsdf.py` would catch.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from g4splat_shared.camera import Camera

from g4splat.mesh.config import MeshConfig
from g4splat.mesh.types import TriangleMesh, from_open3d


@dataclass(frozen=True)
class DepthView:
    """One depth map to fuse, with its colours.

    Attributes:
        camera: the view (OpenCV axes, world-to-camera), sized like `depth`.
        depth: [H, W] float z-depth (not ray length); 0 or non-finite = not fused.
        rgb: [H, W, 3] float colours in [0, 1].
        normals: [H, W, 3] unit world normals facing the camera, 0 where unknown; None when the
            view has none (then only `SurfaceMethod.TSDF` can use it).
    """

    camera: Camera
    depth: np.ndarray
    rgb: np.ndarray
    normals: np.ndarray | None = None

    def __post_init__(self) -> None:
        shape = (self.camera.height, self.camera.width)
        if self.depth.shape != shape:
            raise ValueError(f"depth must be {list(shape)}, got {list(self.depth.shape)}")
        if self.rgb.shape != (*shape, 3):
            raise ValueError(f"rgb must be {[*shape, 3]}, got {list(self.rgb.shape)}")
        if self.normals is not None and self.normals.shape != (*shape, 3):
            raise ValueError(f"normals must be {[*shape, 3]}, got {list(self.normals.shape)}")


@dataclass(frozen=True)
class TsdfParams:
    """Resolved fusion settings, in scene units.

    Attributes:
        voxel_size: voxel edge.
        sdf_trunc: truncation distance of the signed distance (a few voxels).
        depth_max: depths beyond this are ignored.
    """

    voxel_size: float
    sdf_trunc: float
    depth_max: float


def derive_tsdf_params(depths: Sequence[np.ndarray], config: MeshConfig) -> TsdfParams:
    """Voxel size, truncation and depth range from the depth maps, unless `config` fixes them.

    Args:
        depths: [H, W] depth maps (0 = invalid) of the views to fuse.
        config: `depth_max` and `voxel_size` override the derived values.
    Raises:
        ValueError: no valid depth in any map and no `depth_max` given.
    """
    depth_max = config.depth_max
    if depth_max is None:
        valid = np.concatenate([d[np.isfinite(d) & (d > 0)].ravel() for d in depths] or [np.zeros(0)])
        if valid.size == 0:
            raise ValueError("no valid depth to fuse")
        depth_max = float(np.percentile(valid, config.depth_percentile)) * config.depth_margin
    voxel_size = config.voxel_size if config.voxel_size is not None else depth_max / config.resolution
    sdf_trunc = config.sdf_trunc_voxels * voxel_size
    return TsdfParams(voxel_size=voxel_size, sdf_trunc=sdf_trunc, depth_max=depth_max)


def fuse_tsdf(views: Iterable[DepthView], params: TsdfParams) -> TriangleMesh:
    """Integrate `views` into a scalable TSDF volume and extract its zero level set.

    Args:
        views: depth maps with colours and cameras.
        params: voxel size, truncation, maximum depth.
    Returns:
        The marching-cubes mesh with vertex colours (empty when nothing was observed).
    """
    import open3d as o3d

    volume = o3d.pipelines.integration.ScalableTSDFVolume(
        voxel_length=params.voxel_size,
        sdf_trunc=params.sdf_trunc,
        color_type=o3d.pipelines.integration.TSDFVolumeColorType.RGB8,
    )
    for view in views:
        depth = np.where(np.isfinite(view.depth) & (view.depth > 0), view.depth, 0.0).astype(np.float32)
        rgb = (np.clip(view.rgb, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            o3d.geometry.Image(np.ascontiguousarray(rgb)),
            o3d.geometry.Image(np.ascontiguousarray(depth)),
            depth_scale=1.0,
            depth_trunc=params.depth_max,
            convert_rgb_to_intensity=False,
        )
        cam = view.camera
        intrinsic = o3d.camera.PinholeCameraIntrinsic(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy)
        volume.integrate(rgbd, intrinsic, cam.world_to_camera)
    return from_open3d(volume.extract_triangle_mesh())
