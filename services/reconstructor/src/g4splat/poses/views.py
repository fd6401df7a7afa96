"""The views of a job: which images train and which are held out, with pinhole cameras.

`PosedViews` is what the poses stage publishes (`work/poses/views.json`) and every later stage
reads; its cameras are pinhole (undistorted) and describe the image at `image_path`.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from g4splat_shared.atomic import atomic_write_json
from g4splat_shared.camera import Camera

from g4splat.job.layout import VIEWS_FILE

"""Where the poses stage publishes the views, relative to the job folder."""


@dataclass(frozen=True)
class PosedView:
    """An image and its pinhole camera (`camera.name` is the image name in the scene)."""

    camera: Camera
    image_path: Path

    @property
    def name(self) -> str:
        return self.camera.name

    @property
    def stem(self) -> str:
        return Path(self.camera.name).stem


@dataclass(frozen=True)
class PosedViews:
    """Training and held-out test views, in a fixed order."""

    train: tuple[PosedView, ...]
    test: tuple[PosedView, ...]

    def train_cameras(self) -> list[Camera]:
        return [v.camera for v in self.train]

    def save(self, out_dir: Path) -> Path:
        doc = {"train": [_view_to_json(v) for v in self.train], "test": [_view_to_json(v) for v in self.test]}
        return atomic_write_json(Path(out_dir) / VIEWS_FILE, doc)

    @classmethod
    def load(cls, out_dir: Path) -> PosedViews:
        path = Path(out_dir) / VIEWS_FILE
        if not path.exists():
            raise FileNotFoundError(f"{path} is missing: the poses stage has not run")
        doc = json.loads(path.read_text())
        return cls(
            train=tuple(_view_from_json(v) for v in doc["train"]),
            test=tuple(_view_from_json(v) for v in doc["test"]),
        )


def _view_to_json(view: PosedView) -> dict[str, Any]:
    cam = view.camera
    return {
        "name": cam.name,
        "image": str(view.image_path),
        "width": cam.width,
        "height": cam.height,
        "K": cam.K.tolist(),
        "world_to_camera": cam.world_to_camera.tolist(),
    }


def _view_from_json(doc: dict[str, Any]) -> PosedView:
    camera = Camera(
        K=np.array(doc["K"]),
        width=int(doc["width"]),
        height=int(doc["height"]),
        world_to_camera=np.array(doc["world_to_camera"]),
        name=doc["name"],
    )
    return PosedView(camera=camera, image_path=Path(doc["image"]))


def spread_views(cameras: Sequence[Camera], count: int) -> list[int]:
    """Indices of `count` cameras that cover the set: farthest-point sampling.

    The distance between two cameras is the distance of their centres divided by the spread
    of all centres (median distance to their mean), plus the distance of their unit viewing
    directions, so that views from one spot looking different ways also count as different.
    Sampling starts from the medoid; ties go to the lower index, so the result is deterministic.

    Args:
        cameras: the candidates (at least `count`).
        count: how many to pick, >= 1.
    Returns:
        `count` distinct indices into `cameras`, in the order picked.
    """
    n = len(cameras)
    if not 1 <= count <= n:
        raise ValueError(f"cannot pick {count} of {n} views")
    centers = np.stack([c.center for c in cameras])
    forward = np.stack([c.R[2] for c in cameras])
    spread = float(np.median(np.linalg.norm(centers - centers.mean(0), axis=1)))
    scaled = centers / spread if spread > 1e-9 else np.zeros_like(centers)
    dist = np.linalg.norm(scaled[:, None] - scaled[None], axis=-1) + np.linalg.norm(
        forward[:, None] - forward[None], axis=-1
    )
    picked = [int(np.argmin(dist.sum(axis=1)))]
    nearest = dist[picked[0]].copy()
    while len(picked) < count:
        nearest[picked] = -1.0
        nxt = int(np.argmax(nearest))
        picked.append(nxt)
        nearest = np.minimum(nearest, dist[nxt])
    return picked


def evenly_spaced(items: Sequence[Any], count: int | None) -> list[Any]:
    """At most `count` items spread evenly over `items` (all of them when count is None)."""
    if count is None or count >= len(items):
        return list(items)
    if count <= 0:
        return []
    index = np.round(np.linspace(0, len(items) - 1, count)).astype(int)
    return [items[i] for i in index]


def downscaled(camera: Camera, downscale: float) -> Camera:
    """`camera` at 1/downscale resolution, rounded as `g4splat.render.views.resize_view` rounds."""
    if downscale == 1.0:
        return camera
    return camera.resized(max(1, round(camera.width / downscale)), max(1, round(camera.height / downscale)))
