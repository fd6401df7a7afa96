"""`work/planes/`: what the planes stage publishes and training reads.

    work/planes/
      planes_index.json          unit scale, per view: name, stem, planes, initial-depth alignment
      global_planes.json         merge state (ids, members, next id) for incremental updates
      <stem>.labels.npy          [H, W] int16 local plane per pixel, -1 = no plane
      <stem>.depth.npy           [H, W] float32 plane-aware z-depth, NaN = invalid
      <stem>.normals.npy         [H, W, 3] float32 camera-frame normals facing the camera, NaN = invalid
      <stem>.curvature.npy       [H, W] float32 mean curvature (k1 + k2) / 2: 0 on planes, the
                                 chart's elsewhere
      <stem>.source.npy          [H, W] uint8 DepthSource per pixel
      <stem>.layout_depth.npy    views with a layout (`g4splat.layout`): [H, W] float32 its
      <stem>.layout_confidence.npy   z-depth (NaN none), confidence in [0, 1] and
      <stem>.orientation.npy         uint8 Orientation labels, before the merge
      <stem>.layout.png          picture: orientation | layout depth | what supervises
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from g4splat_shared.atomic import atomic_write_json, atomic_write_with

from g4splat.job.layout import PLANES_DIR, PLANES_MEMBERSHIP_FILE
from g4splat.job.layout import PLANES_INDEX_FILE as INDEX_FILE


@dataclass(frozen=True)
class ViewPlaneDepth:
    """One view's published plane-aware supervision.

    Attributes:
        name: image name; labels: [H, W] int16; depth: [H, W] float32 (NaN invalid);
        normals: [H, W, 3] float32; curvature: [H, W] float32; source: [H, W] uint8.
    """

    name: str
    labels: np.ndarray
    depth: np.ndarray
    normals: np.ndarray
    curvature: np.ndarray
    source: np.ndarray

    @property
    def stem(self) -> str:
        return Path(self.name).stem


def _save_npy(path: Path, array: np.ndarray) -> None:
    atomic_write_with(path, lambda tmp: np.save(tmp, array))


def save_view(out_dir: Path, view: ViewPlaneDepth) -> None:
    folder = Path(out_dir) / PLANES_DIR
    _save_npy(folder / f"{view.stem}.labels.npy", view.labels.astype(np.int16))
    _save_npy(folder / f"{view.stem}.depth.npy", view.depth.astype(np.float32))
    _save_npy(folder / f"{view.stem}.normals.npy", view.normals.astype(np.float32))
    _save_npy(folder / f"{view.stem}.curvature.npy", view.curvature.astype(np.float32))
    _save_npy(folder / f"{view.stem}.source.npy", view.source.astype(np.uint8))


def save_index(out_dir: Path, unit_scale: float, views: list[dict[str, Any]]) -> Path:
    """Written last: a folder with the index holds every view it lists."""
    return atomic_write_json(Path(out_dir) / PLANES_DIR / INDEX_FILE, {"unit_scale": unit_scale, "views": views})


def load_view(out_dir: Path, name: str) -> ViewPlaneDepth:
    folder = Path(out_dir) / PLANES_DIR
    stem = Path(name).stem
    return ViewPlaneDepth(
        name=name,
        labels=np.load(folder / f"{stem}.labels.npy"),
        depth=np.load(folder / f"{stem}.depth.npy"),
        normals=np.load(folder / f"{stem}.normals.npy"),
        curvature=np.load(folder / f"{stem}.curvature.npy"),
        source=np.load(folder / f"{stem}.source.npy"),
    )


def load_plane_depths(out_dir: Path) -> dict[str, ViewPlaneDepth]:
    """Every published view, by image name.

    Raises:
        FileNotFoundError: the planes stage has not run.
    """
    index = Path(out_dir) / PLANES_DIR / INDEX_FILE
    if not index.exists():
        raise FileNotFoundError(f"{index} is missing: the planes stage has not run")
    doc = json.loads(index.read_text())
    return {entry["name"]: load_view(out_dir, entry["name"]) for entry in doc["views"]}


def membership_path(out_dir: Path) -> Path:
    return Path(out_dir) / PLANES_DIR / PLANES_MEMBERSHIP_FILE


@dataclass(frozen=True)
class ViewLayoutMaps:
    """One view's published layout (before its merge into the plane-aware depth).

    Attributes:
        name: image name; depth: [H, W] float32 (NaN none); confidence: [H, W] float32;
        orientation: [H, W] uint8 `g4splat.layout.orientation.Orientation`.
    """

    name: str
    depth: np.ndarray
    confidence: np.ndarray
    orientation: np.ndarray


def save_layout(out_dir: Path, maps: ViewLayoutMaps) -> None:
    folder = Path(out_dir) / PLANES_DIR
    stem = Path(maps.name).stem
    _save_npy(folder / f"{stem}.layout_depth.npy", maps.depth.astype(np.float32))
    _save_npy(folder / f"{stem}.layout_confidence.npy", maps.confidence.astype(np.float32))
    _save_npy(folder / f"{stem}.orientation.npy", maps.orientation.astype(np.uint8))


def load_layout(out_dir: Path, name: str) -> ViewLayoutMaps | None:
    """The view's layout maps, None when it got no layout."""
    folder = Path(out_dir) / PLANES_DIR
    stem = Path(name).stem
    if not (folder / f"{stem}.layout_depth.npy").exists():
        return None
    return ViewLayoutMaps(
        name=name,
        depth=np.load(folder / f"{stem}.layout_depth.npy"),
        confidence=np.load(folder / f"{stem}.layout_confidence.npy"),
        orientation=np.load(folder / f"{stem}.orientation.npy"),
    )
