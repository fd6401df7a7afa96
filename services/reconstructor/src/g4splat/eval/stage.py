"""Stage `eval`: metrics against the scene's ground truth (`metrics.json`), when it has any.

The test views are the job's (`work/poses/views.json`), which may be fewer than the scene's
split lists; their photos are the pinhole (undistorted) images the renders correspond to.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from g4splat_shared.atomic import atomic_write_json
from g4splat_shared.scene_io import Scene, read_rgb

from g4splat.eval.evaluate import evaluate_output
from g4splat.job.context import JobContext
from g4splat.job.layout import METRICS_FILE
from g4splat.poses.posed_scene import load_posed_scene, posed_scene_dir
from g4splat.poses.views import PosedView, PosedViews


class JobGroundTruth:
    """The scene's ground truth seen through the job's test views (`GroundTruth` protocol)."""

    def __init__(self, scene: Scene, test_views: tuple[PosedView, ...]) -> None:
        self._scene = scene
        self._views = {v.name: v for v in test_views}

    @property
    def gt_mesh_path(self) -> Path | None:
        return self._scene.gt_mesh_path

    def test_names(self) -> list[str]:
        return list(self._views)

    def read_image(self, name: str) -> np.ndarray:
        return read_rgb(self._views[name].image_path)

    def read_gt_depth(self, name: str) -> np.ndarray | None:
        return self._scene.read_gt_depth(name)

    def has_any(self) -> bool:
        return self.gt_mesh_path is not None or bool(self._views)


class EvalStage:
    name = "eval"

    def run(self, ctx: JobContext) -> dict[str, Any]:
        scene = load_posed_scene(posed_scene_dir(ctx))
        truth = JobGroundTruth(scene, PosedViews.load(ctx.out_dir).test)
        if not truth.has_any():
            return {"skipped": "the scene has neither a ground-truth mesh nor test views"}
        report = evaluate_output(ctx.out_dir, truth, ctx.config.eval, seed=ctx.seed, report=ctx.report)
        doc = report.to_json()
        atomic_write_json(ctx.out_dir / METRICS_FILE, doc)
        return _headline(doc)


def _headline(doc: dict[str, Any]) -> dict[str, Any]:
    """The few numbers worth a glance in the manifest."""
    out: dict[str, Any] = {}
    for protocol, mesh in (doc.get("mesh") or {}).items():
        if mesh:
            for key in ("chamfer_cm", "fscore_pct", "normal_consistency"):
                out[f"{protocol}.{key}"] = mesh.get(key)
    for part, keys in (("rendering", ("psnr_db", "ssim")), ("depth", ("abs_rel",))):
        mean = (doc.get(part) or {}).get("mean") or {}
        for key in keys:
            if key in mean:
                out[f"{part}.{key}"] = mean[key]
    return out
