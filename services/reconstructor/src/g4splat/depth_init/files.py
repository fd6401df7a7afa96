"""`work/depth_init/`: what the depth_init stage publishes and the charts stage reads.

    work/depth_init/
      depth_init.json         backend, kind, per view: name, stem, fit, valid fraction
      <stem>.raw.npy          [H, W] float32 the backend's values (depth or disparity, NaN = none)
      <stem>.confidence.npy   [H, W] float32 the backend's confidence in [0, 1]
      <stem>.depth.npy        [H, W] float32 aligned z-depth, NaN where invalid
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from g4splat_shared.atomic import atomic_write_json, atomic_write_with

from g4splat.depth_init.align import AlignedDepth, ScaleShift
from g4splat.depth_init.backend import DepthEstimate, DepthKind
from g4splat.job.layout import DEPTH_INIT_DIR

INDEX_FILE = "depth_init.json"


@dataclass(frozen=True)
class InitialDepth:
    """One training view's initial depth."""

    name: str
    estimate: DepthEstimate
    aligned: AlignedDepth

    @property
    def stem(self) -> str:
        return Path(self.name).stem


@dataclass(frozen=True)
class InitialDepths:
    """Every training view's initial depth, in the order of `PosedViews.train`."""

    backend: str
    views: tuple[InitialDepth, ...]

    def by_name(self, name: str) -> InitialDepth:
        for view in self.views:
            if view.name == name:
                return view
        raise KeyError(f"no initial depth for view {name!r}")

    def save(self, out_dir: Path) -> Path:
        folder = Path(out_dir) / DEPTH_INIT_DIR
        entries = []
        for view in self.views:
            _save_npy(folder / f"{view.stem}.raw.npy", view.estimate.values)
            _save_npy(folder / f"{view.stem}.confidence.npy", view.estimate.confidence)
            _save_npy(folder / f"{view.stem}.depth.npy", view.aligned.depth)
            entries.append(
                {
                    "name": view.name,
                    "stem": view.stem,
                    "kind": view.estimate.kind.value,
                    "fit": asdict(view.aligned.fit) if view.aligned.fit is not None else None,
                    "valid_fraction": float(np.isfinite(view.aligned.depth).mean()),
                }
            )
        return atomic_write_json(folder / INDEX_FILE, {"backend": self.backend, "views": entries})

    @classmethod
    def load(cls, out_dir: Path) -> InitialDepths:
        folder = Path(out_dir) / DEPTH_INIT_DIR
        index = folder / INDEX_FILE
        if not index.exists():
            raise FileNotFoundError(f"{index} is missing: the depth_init stage has not run")
        doc = json.loads(index.read_text())
        views = []
        for entry in doc["views"]:
            stem = entry["stem"]
            estimate = DepthEstimate(
                values=np.load(folder / f"{stem}.raw.npy"),
                kind=DepthKind(entry["kind"]),
                confidence=np.load(folder / f"{stem}.confidence.npy"),
            )
            depth = np.load(folder / f"{stem}.depth.npy")
            confidence = np.where(np.isfinite(depth), estimate.confidence, 0.0).astype(np.float32)
            fit = ScaleShift(**entry["fit"]) if entry["fit"] is not None else None
            views.append(InitialDepth(entry["name"], estimate, AlignedDepth(depth, confidence, fit)))
        return cls(backend=doc["backend"], views=tuple(views))

    def summary(self) -> dict[str, Any]:
        return {
            "backend": self.backend,
            "valid_fraction": {v.name: round(float(np.isfinite(v.aligned.depth).mean()), 4) for v in self.views},
            "aligned_views": sum(v.aligned.fit is not None for v in self.views),
        }


def _save_npy(path: Path, array: np.ndarray) -> None:
    atomic_write_with(path, lambda tmp: np.save(tmp, np.asarray(array, dtype=np.float32)))
