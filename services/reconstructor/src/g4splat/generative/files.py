"""`work/loop{k}/`: what one generative loop keeps, so that a resumed job repeats no inpainting.

    work/loop{k}/
      inpaint.json                 InpaintRecord: the selected cameras, their invisible fractions,
                                   the request id and timings; written last of the inpainting phase
      views/<stem>.render.png      [H, W, 3] the surfels' render at the selected camera
      views/<stem>.mask.png        [H, W] 255 where the render is seen (kept), 0 where inpainted
      views/<stem>.depth.npy       [H, W] float32 rendered z-depth, NaN where nothing is hit
      views/<stem>.completed.png   the inpainter's completion
      views/<stem>.image.png       the colours trained on (the completion after colour consistency)
      views/<stem>.gdepth.npy      [H, W] float32 the view's supervision depth, NaN = unknown
      views/<stem>.normals.npy     [H, W, 3] float32 camera-frame supervision normals, NaN = unknown
      loop.json                    LoopRecord: the whole loop's figures (after training)
      surfels.pt                   the surfels after the loop's training

Generated views are named `loop{k}_{i:03d}.png`; their stems name the files above.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from g4splat_shared.atomic import atomic_write_json, atomic_write_with
from g4splat_shared.camera import Camera
from PIL import Image

from g4splat.job.layout import LOOP_RECORD, finished_loops, loop_dir

INPAINT_RECORD = "inpaint.json"
VIEWS = "views"


def generated_name(loop: int, index: int) -> str:
    return f"loop{loop}_{index:03d}.png"


def view_file(out_dir: Path, loop: int, name: str, kind: str) -> Path:
    """`work/loop{k}/views/<stem>.<kind>`, e.g. kind 'render.png' or 'depth.npy'."""
    return loop_dir(out_dir, loop) / VIEWS / f"{Path(name).stem}.{kind}"


def camera_to_json(camera: Camera) -> dict[str, Any]:
    return {
        "name": camera.name,
        "width": camera.width,
        "height": camera.height,
        "K": camera.K.tolist(),
        "world_to_camera": camera.world_to_camera.tolist(),
    }


def camera_from_json(doc: Mapping[str, Any]) -> Camera:
    return Camera(
        K=np.asarray(doc["K"], dtype=np.float64),
        width=int(doc["width"]),
        height=int(doc["height"]),
        world_to_camera=np.asarray(doc["world_to_camera"], dtype=np.float64),
        name=str(doc["name"]),
    )


@dataclass(frozen=True)
class SelectedView:
    """One view a loop generated.

    Attributes:
        camera: its camera (`camera.name` is the generated view's name).
        origin: which candidate set it came from ('plane' or 'ellipse').
        invisible_fraction: share of its pixels not seen by the training views (inpainted).
    """

    camera: Camera
    origin: str
    invisible_fraction: float

    @property
    def name(self) -> str:
        return self.camera.name

    def to_json(self) -> dict[str, Any]:
        return {"camera": camera_to_json(self.camera), "origin": self.origin, "invisible_fraction": self.invisible_fraction}

    @classmethod
    def from_json(cls, doc: Mapping[str, Any]) -> SelectedView:
        return cls(camera_from_json(doc["camera"]), str(doc["origin"]), float(doc["invisible_fraction"]))


@dataclass(frozen=True)
class InpaintRecord:
    """The inpainting phase of one loop; its presence means the completions are on disk.

    Attributes:
        loop: 1-based loop index; backend: the inpainter; request_id: the inpaint request
        (empty when no view was selected); candidates: cameras considered, by origin;
        views: the selected views, in request order; seconds: wall time per step.
    """

    loop: int
    backend: str
    request_id: str
    candidates: dict[str, int]
    views: tuple[SelectedView, ...]
    seconds: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {
            "loop": self.loop,
            "backend": self.backend,
            "request_id": self.request_id,
            "candidates": dict(self.candidates),
            "views": [v.to_json() for v in self.views],
            "seconds": dict(self.seconds),
        }

    @classmethod
    def from_json(cls, doc: Mapping[str, Any]) -> InpaintRecord:
        return cls(
            loop=int(doc["loop"]),
            backend=str(doc["backend"]),
            request_id=str(doc["request_id"]),
            candidates={str(k): int(v) for k, v in doc["candidates"].items()},
            views=tuple(SelectedView.from_json(v) for v in doc["views"]),
            seconds={str(k): float(v) for k, v in doc.get("seconds", {}).items()},
        )


def save_inpaint_record(out_dir: Path, record: InpaintRecord) -> Path:
    return atomic_write_json(loop_dir(out_dir, record.loop) / INPAINT_RECORD, record.to_json())


def load_inpaint_record(out_dir: Path, loop: int) -> InpaintRecord | None:
    """The loop's inpainting phase, or None when it has not finished (or a file it lists is gone)."""
    path = loop_dir(out_dir, loop) / INPAINT_RECORD
    if not path.exists():
        return None
    record = InpaintRecord.from_json(json.loads(path.read_text()))
    kinds = ("render.png", "mask.png", "depth.npy", "completed.png")
    if not all(view_file(out_dir, loop, v.name, kind).exists() for v in record.views for kind in kinds):
        return None
    return record


def save_loop_record(out_dir: Path, loop: int, doc: dict[str, Any]) -> Path:
    return atomic_write_json(loop_dir(out_dir, loop) / LOOP_RECORD, doc)


def load_loop_record(out_dir: Path, loop: int) -> dict[str, Any] | None:
    path = loop_dir(out_dir, loop) / LOOP_RECORD
    return json.loads(path.read_text()) if path.exists() else None


def generated_views(out_dir: Path) -> list[tuple[Camera, Path]]:
    """Every finished loop's generated views: camera and the image trained on, in loop order."""
    out = []
    for loop in finished_loops(out_dir):
        record = load_inpaint_record(out_dir, loop)
        if record is None:
            continue
        out += [(v.camera, view_file(out_dir, loop, v.name, "image.png")) for v in record.views]
    return out


def save_png(path: Path, image: np.ndarray) -> Path:
    """`image` [H, W, 3] uint8 or [H, W] bool/uint8, atomically."""
    array = np.asarray(image)
    if array.dtype == bool:
        array = array.astype(np.uint8) * 255
    return atomic_write_with(path, lambda tmp: Image.fromarray(array).save(tmp, format="PNG"))


def read_png(path: Path) -> np.ndarray:
    return np.asarray(Image.open(path))


def read_mask(path: Path) -> np.ndarray:
    """[H, W] bool from a mask PNG written by `save_png`."""
    return read_png(path) > 127


def save_npy(path: Path, array: np.ndarray) -> Path:
    return atomic_write_with(path, lambda tmp: np.save(tmp, np.asarray(array, dtype=np.float32)))


def load_npy(path: Path) -> np.ndarray:
    return np.load(path)
