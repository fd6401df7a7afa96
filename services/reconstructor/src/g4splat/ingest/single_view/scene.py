"""The posed scene folder of a single photo: the photo, the generated views around it, their
cameras (sparse/0), initial points and the split, so the poses stage takes it as given poses."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from g4splat_shared.camera import Camera
from g4splat_shared.enums import InpainterBackend
from g4splat_shared.scene_io import Split, write_colmap_text, write_split
from g4splat_shared.scene_io.colmap import SparsePoints
from g4splat_shared.scene_io.scene import METADATA_FILE, SPARSE_MODEL_DIR

from g4splat.core.errors import UserError
from g4splat.ingest.config import IngestConfig
from g4splat.ingest.images import UnreadableImage, read_photo, write_photo
from g4splat.ingest.single_view.camera_path import generated_cameras, path_centre
from g4splat.ingest.single_view.config import SingleViewConfig
from g4splat.ingest.single_view.generate import generate_surrounding_views, require_single_view_backend
from g4splat.ingest.single_view.intrinsics import photo_intrinsics
from g4splat.ingest.working_view import working_view
from g4splat.job.inpaint import Inpainter

Report = Callable[[float, str], None]


@dataclass(frozen=True)
class SingleViewScene:
    """What `build_single_view_scene` wrote.

    Attributes:
        photo: the photo's name in images/; generated: the generated views' names, path order.
        size: (width, height) of every image.
        resized: whether the photo was downscaled to the working size.
        intrinsics_source: 'exif_35mm', 'exif_focal_plane' or 'default_fov'.
        focal_px: the focal length used, in pixels.
    """

    photo: str
    generated: tuple[str, ...]
    size: tuple[int, int]
    resized: bool
    intrinsics_source: str
    focal_px: float

    def summary(self, config: SingleViewConfig, backend: InpainterBackend) -> dict[str, Any]:
        return {
            "backend": InpainterBackend(backend).value,
            "generated_views": len(self.generated),
            "path": config.path.value,
            "centre_distance": config.centre_distance,
            "intrinsics": self.intrinsics_source,
            "focal_px": round(self.focal_px, 3),
            "scale": "unknown",
        }


def prior_points(photo: np.ndarray, camera: Camera, distance: float, count: int) -> SparsePoints:
    """The photo's pixels on the plane through the path centre facing the camera (z = distance
    in the photo's camera), on a grid of about `count` pixels."""
    height, width = photo.shape[:2]
    step = max(1, int(np.sqrt(height * width / count)))
    v, u = np.mgrid[step // 2 : height : step, step // 2 : width : step]
    pixels = np.stack([u.ravel(), v.ravel(), np.ones(u.size)], axis=1).astype(np.float64)
    rays = pixels @ np.linalg.inv(camera.K).T
    cam_points = rays * distance
    c2w = np.linalg.inv(camera.world_to_camera)
    xyz = cam_points @ c2w[:3, :3].T + c2w[:3, 3]
    rgb = photo[v.ravel(), u.ravel()]
    return SparsePoints(xyz=xyz, rgb=rgb, error=np.zeros(len(xyz)), ids=np.arange(1, len(xyz) + 1))


def build_single_view_scene(
    photo_path: Path,
    build: Path,
    ingest: IngestConfig,
    config: SingleViewConfig,
    backend: InpainterBackend,
    seed: int,
    report: Report,
    inpainter: Inpainter | None,
) -> SingleViewScene:
    """Fill the empty folder `build` with the posed scene of the photo at `photo_path`.

    The photo keeps the identity pose; the generated views follow `config.path` around the
    centre `config.centre_distance` in front of it. scene.json records the up direction (the
    photo's -y) and how the scene was made.

    Raises:
        UserError: the backend cannot generate views (see `generate_surrounding_views`), or the
            photo does not decode.
    """
    require_single_view_backend(backend)
    if inpainter is None:
        raise RuntimeError(
            "a single photo needs the job's inpaint client to generate the views around it: the caller "
            "that builds the JobContext passes one"
        )
    try:
        photo = read_photo(photo_path)
    except UnreadableImage as exc:
        raise UserError(f"cannot read the photo: {exc}", code="bad_image") from exc
    view = working_view(photo.rgb, None, ingest.max_image_size)
    height, width = view.rgb.shape[:2]
    intrinsics = photo_intrinsics(photo_path, width, height, config.default_fov_degrees)
    name = f"{photo_path.stem}.png"
    camera = Camera(K=intrinsics.K, width=width, height=height, world_to_camera=np.eye(4), name=name)
    targets = [
        Camera(K=t.K, width=t.width, height=t.height, world_to_camera=t.world_to_camera, name=f"{t.name}.png")
        for t in generated_cameras(camera, config)
    ]
    report(0.05, f"generating {len(targets)} views around the photo ({InpainterBackend(backend).value})")
    images = generate_surrounding_views(view.rgb, camera, targets, backend, seed, config.steps, inpainter)
    folder = build / "images"
    folder.mkdir(parents=True)
    write_photo(folder / name, view.rgb, jpeg_quality=ingest.jpeg_quality)
    for target, image in zip(targets, images):
        write_photo(folder / target.name, image, jpeg_quality=ingest.jpeg_quality)
    report(0.95, "writing the posed scene")
    points = prior_points(view.rgb, camera, config.centre_distance, config.prior_points)
    write_colmap_text(build / SPARSE_MODEL_DIR, [camera, *targets], points)
    names = [camera.name, *(t.name for t in targets)]
    write_split(build / "split.json", Split(train=names, test=[]))
    metadata = {
        "up": [0.0, -1.0, 0.0],
        "single_view": {
            "photo": name,
            "centre": path_centre(camera, config.centre_distance).tolist(),
            "backend": InpainterBackend(backend).value,
        },
    }
    (build / METADATA_FILE).write_text(json.dumps(metadata, indent=2) + "\n")
    return SingleViewScene(
        photo=name,
        generated=tuple(t.name for t in targets),
        size=(width, height),
        resized=bool(view.resized),
        intrinsics_source=intrinsics.source,
        focal_px=float(intrinsics.K[0, 0]),
    )
