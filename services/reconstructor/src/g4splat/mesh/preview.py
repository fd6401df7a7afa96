"""A shaded picture of a mesh by ray casting (works headless, unlike Open3D's renderers)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from g4splat_shared.camera import Camera

from g4splat.mesh.types import TriangleMesh

# Share of the light that does not depend on the surface orientation, so that faces seen edge-on
# still show their colour.
AMBIENT = 0.35


def preview_camera(cameras: Sequence[Camera], width: int, zoom_out: float = 1.4) -> Camera:
    """The view of the preview: the input camera nearest the cameras' centroid, widened.

    Args:
        cameras: the training cameras (at least one).
        width: preview width in pixels; the height keeps the camera's aspect ratio.
        zoom_out: focal length divided by this (> 1 shows more than any input view).
    """
    centers = np.stack([c.center for c in cameras])
    base = cameras[int(np.argmin(np.linalg.norm(centers - centers.mean(0), axis=1)))]
    height = max(1, round(base.height * width / base.width))
    cam = base.resized(width, height)
    K = cam.K.copy()
    K[0, 0] /= zoom_out
    K[1, 1] /= zoom_out
    return replace(cam, K=K, name="mesh_preview")


def render_mesh_preview(
    mesh: TriangleMesh, camera: Camera, background: tuple[float, float, float] = (1.0, 1.0, 1.0)
) -> np.ndarray:
    """Vertex colours times headlight Lambert shading, seen from `camera`.

    Args:
        mesh: the surface; faces are lit from both sides.
        camera: the viewpoint (pinhole, distortion ignored).
        background: RGB in [0, 1] where no triangle is hit.
    Returns:
        [H, W, 3] uint8 image.
    """
    bg = np.asarray(background, dtype=np.float64)
    image = np.broadcast_to(bg, (camera.height, camera.width, 3)).copy()
    if not mesh.is_empty():
        import open3d as o3d

        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(
            o3d.core.Tensor(mesh.vertices.astype(np.float32)),
            o3d.core.Tensor(mesh.triangles.astype(np.uint32)),
        )
        origin, dirs = camera.pixel_rays()
        unit = dirs / np.linalg.norm(dirs, axis=-1, keepdims=True)
        rays = np.concatenate([np.broadcast_to(origin, unit.shape), unit], axis=-1).astype(np.float32)
        hit = scene.cast_rays(o3d.core.Tensor(rays))
        t_hit = hit["t_hit"].numpy()
        seen = np.isfinite(t_hit)
        prim = hit["primitive_ids"].numpy()[seen].astype(np.int64)
        uv = hit["primitive_uvs"].numpy()[seen].astype(np.float64)
        normals = hit["primitive_normals"].numpy()[seen].astype(np.float64)
        corners = mesh.triangles[prim]
        weights = np.stack([1.0 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], axis=1)
        color = np.einsum("nk,nkc->nc", weights, mesh.colors[corners])
        lambert = np.abs(np.einsum("nc,nc->n", normals, unit[seen]))
        image[seen] = color * (AMBIENT + (1.0 - AMBIENT) * lambert[:, None])
    return (np.clip(image, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
