"""`ChartSet`: what the charts stage publishes for later stages (training, planes, generation).

    work/charts/
      charts.json                  views in training order: name, stem, camera at chart size
      <stem>.depth.npy             [H, W] float32 chart z-depth (scene units)
      <stem>.normals.npy           [H, W, 3] float32 camera-frame normals facing the camera
      <stem>.curvature.npy         [H, W] float32 mean curvature (k1 + k2) / 2, 1 / scene units
      <stem>.confidence.npy        [H, W] float32 learnt confidence (>= 1)
      <stem>.visibility.npy        [H, W] int32 how many other training views see the pixel
      <stem>.measured.npy          [H, W] bool, False where the initial depth was interpolated
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from g4splat_shared.atomic import atomic_write_json, atomic_write_with
from g4splat_shared.camera import Camera

from g4splat.job.layout import CHARTS_DIR

INDEX_FILE = "charts.json"
_LAYERS = {
    "depth": np.float32,
    "normals": np.float32,
    "curvature": np.float32,
    "confidence": np.float32,
    "visibility": np.int32,
    "measured": np.bool_,
}


@dataclass(frozen=True)
class Chart:
    """One view's chart; every map has the camera's size [H, W].

    Attributes:
        camera: the view's camera at chart resolution.
        depth: [H, W] z-depth, finite and > 0.
        normals: [H, W, 3] camera-frame unit normals (0 on the one-pixel border).
        curvature: [H, W] mean curvature in 1 / scene units (0 where undefined).
        confidence: [H, W] learnt confidence C >= 1 (higher: the chart fits its points there).
        visibility: [H, W] number of other training views that see the pixel's point.
        measured: [H, W] True where the initial depth was measured, not interpolated.
    """

    camera: Camera
    depth: np.ndarray
    normals: np.ndarray
    curvature: np.ndarray
    confidence: np.ndarray
    visibility: np.ndarray
    measured: np.ndarray

    def __post_init__(self) -> None:
        h, w = self.camera.height, self.camera.width
        for name in ("depth", "curvature", "confidence", "visibility", "measured"):
            if getattr(self, name).shape != (h, w):
                shape = getattr(self, name).shape
                raise ValueError(f"chart {self.camera.name!r}: {name} must be [{h}, {w}], got {shape}")
        if self.normals.shape != (h, w, 3):
            raise ValueError(f"chart {self.camera.name!r}: normals must be [{h}, {w}, 3], got {self.normals.shape}")

    @property
    def name(self) -> str:
        return self.camera.name

    @property
    def stem(self) -> str:
        return Path(self.camera.name).stem


@dataclass(frozen=True)
class ChartSet:
    """The charts of the training views, in training-view order."""

    charts: tuple[Chart, ...]

    def names(self) -> list[str]:
        return [c.name for c in self.charts]

    def by_name(self, name: str) -> Chart:
        for chart in self.charts:
            if chart.name == name:
                return chart
        raise KeyError(f"no chart for view {name!r}")

    def save(self, out_dir: Path) -> Path:
        folder = Path(out_dir) / CHARTS_DIR
        entries = []
        for chart in self.charts:
            for layer, dtype in _LAYERS.items():
                array = np.asarray(getattr(chart, layer), dtype=dtype)
                atomic_write_with(folder / f"{chart.stem}.{layer}.npy", lambda tmp, a=array: np.save(tmp, a))
            cam = chart.camera
            entries.append(
                {
                    "name": cam.name,
                    "stem": chart.stem,
                    "width": cam.width,
                    "height": cam.height,
                    "K": cam.K.tolist(),
                    "world_to_camera": cam.world_to_camera.tolist(),
                }
            )
        return atomic_write_json(folder / INDEX_FILE, {"charts": entries})

    @classmethod
    def exists(cls, out_dir: Path) -> bool:
        return (Path(out_dir) / CHARTS_DIR / INDEX_FILE).is_file()

    @classmethod
    def load(cls, out_dir: Path) -> ChartSet:
        folder = Path(out_dir) / CHARTS_DIR
        index = folder / INDEX_FILE
        if not index.exists():
            raise FileNotFoundError(f"{index} is missing: the charts stage has not run")
        charts = []
        for entry in json.loads(index.read_text())["charts"]:
            camera = Camera(
                K=np.array(entry["K"]),
                width=int(entry["width"]),
                height=int(entry["height"]),
                world_to_camera=np.array(entry["world_to_camera"]),
                name=entry["name"],
            )
            layers = {layer: np.load(folder / f"{entry['stem']}.{layer}.npy") for layer in _LAYERS}
            charts.append(Chart(camera=camera, **layers))
        return cls(charts=tuple(charts))
