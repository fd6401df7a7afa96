"""Evaluate an output folder against a scene's ground truth, whatever the folder holds.

Reads (contracts of ARCHITECTURE.md): `OUT/mesh.ply`, `OUT/renders/test/<stem>.png`,
`OUT/depth/test/<stem>.npy`; from the scene its gt mesh, test-view photos and gt depths. A
metric whose inputs are missing is reported absent, with the reason, never raised.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from PIL import Image

from g4splat.eval.config import EvalConfig, MeshProtocol
from g4splat.eval.depth_metrics import DepthMetrics, depth_metrics
from g4splat.eval.image_metrics import psnr, ssim, to_unit_float
from g4splat.eval.mesh_protocol import MeshEvaluation, evaluate_mesh_pair
from g4splat.eval.mesh_sampling import SurfaceMesh, read_mesh, triangle_areas

PRED_MESH = Path("mesh.ply")
RENDERS_DIR = Path("renders/test")
DEPTHS_DIR = Path("depth/test")
LPIPS_SUBDIR = "lpips_vgg"

Report = Callable[[float, str], None]


class GroundTruth(Protocol):
    """What evaluation needs from a scene (`g4splat_shared.scene_io.Scene` provides it)."""

    @property
    def gt_mesh_path(self) -> Path | None: ...

    def test_names(self) -> list[str]: ...

    def read_image(self, name: str) -> np.ndarray: ...

    def read_gt_depth(self, name: str) -> np.ndarray | None: ...


@dataclass(frozen=True)
class ViewRendering:
    """Rendering metrics of one test view; lpips_vgg is None when LPIPS is absent."""

    psnr_db: float
    ssim: float
    lpips_vgg: float | None


@dataclass(frozen=True)
class RenderingReport:
    views: dict[str, ViewRendering]
    mean: ViewRendering


@dataclass(frozen=True)
class DepthReport:
    views: dict[str, DepthMetrics]
    mean: dict[str, float]


@dataclass(frozen=True)
class EvalReport:
    """Everything `metrics.json` holds.

    Attributes:
        config: the settings used.
        seed: seed of the mesh samples.
        mesh: one MeshEvaluation per protocol that ran.
        rendering, depth: None when absent.
        absent: metric key -> why it is not reported.
        notes: fallbacks taken (e.g. a resized photo).
        seconds: wall time per part.
    """

    config: EvalConfig
    seed: int
    mesh: tuple[MeshEvaluation, ...]
    rendering: RenderingReport | None
    depth: DepthReport | None
    absent: dict[str, str]
    notes: tuple[str, ...] = ()
    seconds: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The `metrics.json` document; non-finite numbers become null (JSON has no inf)."""
        by_protocol: dict[str, Any] = {p.value: None for p in MeshProtocol.BOTH.members()}
        for evaluation in self.mesh:
            by_protocol[evaluation.protocol.value] = _mesh_json(evaluation)
        doc = {
            "seed": self.seed,
            "protocol": self.config.protocol.value,
            "thresholds": {
                "fscore_cm": self.config.fscore_threshold_m * 100.0,
                "downsample_voxel_cm": self.config.downsample_voxel_m * 100.0,
            },
            "sample_counts": {
                "reference_normal_samples": self.config.normal_samples,
                "samples": self.config.samples,
            },
            "config": self.config.model_dump(mode="json"),
            "mesh": by_protocol,
            "rendering": None if self.rendering is None else _views_json(self.rendering),
            "depth": None if self.depth is None else _views_json(self.depth),
            "absent": dict(self.absent),
            "notes": list(self.notes),
            "seconds": {k: round(v, 3) for k, v in self.seconds.items()},
        }
        return _finite(doc)


def _mesh_json(evaluation: MeshEvaluation) -> dict[str, Any]:
    normals = asdict(evaluation.normals)
    return {
        **asdict(evaluation.distances),
        "normal_accuracy": normals["normal_accuracy"],
        "normal_completeness": normals["normal_completeness"],
        "normal_consistency": normals["normal_consistency"],
        "normal_accuracy_near": normals["normal_accuracy_near"],
        "normal_completeness_near": normals["normal_completeness_near"],
        "normal_pred_points": normals["pred_points"],
        "normal_gt_points": normals["gt_points"],
        "downsample_voxel_cm": evaluation.downsample_voxel_cm,
        "samples_per_mesh": evaluation.samples_per_mesh,
        "seed": evaluation.seed,
        "area_outside_room_pct": evaluation.area_outside_room_pct,
    }


def _views_json(report: RenderingReport | DepthReport) -> dict[str, Any]:
    mean = report.mean if isinstance(report.mean, dict) else asdict(report.mean)
    return {
        "num_views": len(report.views),
        "mean": mean,
        "views": {stem: asdict(v) for stem, v in report.views.items()},
    }


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def _quiet(fraction: float, message: str) -> None:
    return None


def _load_mesh_pair(pred_dir: Path, scene: GroundTruth) -> tuple[SurfaceMesh, SurfaceMesh] | str:
    """Both meshes, or the reason mesh metrics are absent."""
    gt_path = scene.gt_mesh_path
    if gt_path is None or not Path(gt_path).is_file():
        return "scene has no ground-truth mesh (gt/mesh.ply)"
    pred_path = pred_dir / PRED_MESH
    if not pred_path.is_file():
        return f"no predicted mesh at {pred_path}"
    meshes = []
    for label, path in (("predicted", pred_path), ("ground-truth", Path(gt_path))):
        try:
            mesh = read_mesh(path)
        except ValueError as exc:
            return f"{label} mesh unreadable: {exc}"
        if len(mesh.triangles) == 0 or not np.any(triangle_areas(mesh) > 0):
            return f"{label} mesh {path} has no triangle of positive area"
        meshes.append(mesh)
    return meshes[0], meshes[1]


def _mesh_part(
    pred_dir: Path,
    scene: GroundTruth,
    config: EvalConfig,
    seed: int,
    absent: dict[str, str],
    seconds: dict[str, float],
    report: Report,
) -> tuple[MeshEvaluation, ...]:
    """Mesh metrics for each requested protocol; fills `absent` for those that cannot run."""
    wanted = config.protocol.members()
    for protocol in MeshProtocol.BOTH.members():
        if protocol not in wanted:
            absent[f"mesh.{protocol.value}"] = f"not requested (protocol {config.protocol.value})"
    loaded = _load_mesh_pair(pred_dir, scene)
    if isinstance(loaded, str):
        for protocol in wanted:
            absent[f"mesh.{protocol.value}"] = loaded
        return ()
    pred, gt = loaded
    results = []
    for i, protocol in enumerate(wanted):
        report(i / len(wanted), f"mesh metrics ({protocol.value})")
        start = time.perf_counter()
        results.append(evaluate_mesh_pair(pred, gt, protocol, config, seed))
        seconds[f"mesh.{protocol.value}"] = time.perf_counter() - start
    return tuple(results)


def _read_rgb(path: Path) -> np.ndarray:
    with Image.open(path) as image:
        return np.asarray(image.convert("RGB"))


LpipsFn = Callable[[np.ndarray, np.ndarray], float]


def _lpips_metric(config: EvalConfig) -> tuple[LpipsFn | None, str | None]:
    """LPIPS-VGG as a function of two [H, W, 3] images in [0, 1], or None and why it is absent."""
    if config.weights_dir is None:
        return None, (
            "LPIPS weights not found: no weights folder configured (set G4SPLAT_WEIGHTS_DIR or "
            f"--weights-dir; LPIPS reads <weights_dir>/{LPIPS_SUBDIR}/)"
        )
    # torch loads only when there are weights to run.
    from g4splat.eval.lpips_vgg import LpipsWeightsMissing, load_lpips_vgg, lpips_distance

    try:
        model = load_lpips_vgg(Path(config.weights_dir) / LPIPS_SUBDIR)
    except (LpipsWeightsMissing, ValueError) as exc:
        return None, str(exc)
    return (lambda pred, gt: lpips_distance(model, pred, gt, config.lpips_input)), None


def _rendering_part(
    pred_dir: Path,
    scene: GroundTruth,
    config: EvalConfig,
    absent: dict[str, str],
    notes: list[str],
    report: Report,
) -> RenderingReport | None:
    """PSNR / SSIM / LPIPS-VGG on the test views that have a render."""
    names = scene.test_names()
    if not names:
        absent["rendering"] = "scene has no test views (split.json lists none)"
        return None
    renders = {name: pred_dir / RENDERS_DIR / f"{Path(name).stem}.png" for name in names}
    present = [name for name in names if renders[name].is_file()]
    if not present:
        absent["rendering"] = f"no test-view renders in {pred_dir / RENDERS_DIR}"
        return None
    for name in names:
        if name not in present:
            absent[f"rendering.views.{Path(name).stem}"] = f"no render at {renders[name]}"
    lpips, lpips_reason = _lpips_metric(config)
    if lpips_reason is not None:
        absent["rendering.lpips_vgg"] = lpips_reason
    views: dict[str, ViewRendering] = {}
    for i, name in enumerate(present):
        report(i / len(present), f"rendering metrics ({name})")
        pred = _read_rgb(renders[name])
        gt = np.asarray(scene.read_image(name))[..., :3]
        if gt.shape[:2] != pred.shape[:2]:
            # As G4Splat's image_eval.py: the photo is resized to the render.
            resized = Image.fromarray(gt).resize(pred.shape[1::-1], Image.Resampling.LANCZOS)
            gt = np.asarray(resized)
            notes.append(f"{name}: photo resized to the render's {pred.shape[1]}x{pred.shape[0]}")
        pred_f, gt_f = to_unit_float(pred), to_unit_float(gt)
        view = ViewRendering(
            psnr_db=psnr(pred_f, gt_f),
            ssim=ssim(pred_f, gt_f, config.ssim_window, config.ssim_sigma),
            lpips_vgg=None if lpips is None else lpips(pred_f, gt_f),
        )
        if math.isinf(view.psnr_db):
            notes.append(f"{name}: render equals the photo, PSNR is infinite (null in JSON)")
        views[Path(name).stem] = view
    mean = ViewRendering(
        psnr_db=float(np.mean([v.psnr_db for v in views.values()])),
        ssim=float(np.mean([v.ssim for v in views.values()])),
        lpips_vgg=None if lpips is None else float(np.mean([v.lpips_vgg for v in views.values()])),
    )
    return RenderingReport(views=views, mean=mean)


def _depth_part(
    pred_dir: Path, scene: GroundTruth, absent: dict[str, str], report: Report
) -> DepthReport | None:
    """AbsRel / RMSE / delta < 1.25 on the test views with both a depth and a gt depth."""
    views: dict[str, DepthMetrics] = {}
    names = scene.test_names()
    with_depth = [n for n in names if (pred_dir / DEPTHS_DIR / f"{Path(n).stem}.npy").is_file()]
    with_gt = 0
    for i, name in enumerate(with_depth):
        report(i / len(with_depth), f"depth metrics ({name})")
        gt = scene.read_gt_depth(name)
        if gt is None:
            continue
        with_gt += 1
        stem = Path(name).stem
        pred = np.load(pred_dir / DEPTHS_DIR / f"{stem}.npy")
        if pred.shape != gt.shape:
            absent[f"depth.views.{stem}"] = f"depth size {pred.shape} differs from gt {gt.shape}"
            continue
        metrics = depth_metrics(pred, gt)
        if metrics is None:
            absent[f"depth.views.{stem}"] = "no pixel with both depths known"
            continue
        views[stem] = metrics
    if not views:
        if not names:
            absent["depth"] = "scene has no test views (split.json lists none)"
        elif not with_depth:
            absent["depth"] = f"no test-view depths in {pred_dir / DEPTHS_DIR}"
        elif with_gt == 0:
            absent["depth"] = "scene has no ground-truth depth (gt/depth/) for the test views"
        else:
            absent["depth"] = "no test view has comparable depth"
        return None
    keys = ("abs_rel", "rmse_m", "delta_1_25_pct", "valid_fraction", "gt_coverage")
    mean = {k: float(np.mean([getattr(v, k) for v in views.values()])) for k in keys}
    return DepthReport(views=views, mean=mean)


def evaluate_output(
    pred_dir: str | Path,
    scene: GroundTruth,
    config: EvalConfig,
    seed: int = 0,
    report: Report | None = None,
) -> EvalReport:
    """Every metric the output folder and the scene allow.

    Args:
        pred_dir: the output folder (OUT).
        scene: the scene's ground truth.
        config: thresholds, sample counts, weights folder.
        seed: seed of the mesh samples.
        report: optional progress callback (fraction in [0, 1], message).
    Returns:
        EvalReport; `to_json()` gives the `metrics.json` document.
    """
    pred_dir = Path(pred_dir)
    report = report or _quiet
    absent: dict[str, str] = {}
    notes: list[str] = []
    seconds: dict[str, float] = {}
    mesh = _mesh_part(
        pred_dir, scene, config, seed, absent, seconds, lambda f, m: report(0.6 * f, m)
    )
    start = time.perf_counter()
    rendering = _rendering_part(
        pred_dir, scene, config, absent, notes, lambda f, m: report(0.6 + 0.3 * f, m)
    )
    seconds["rendering"] = time.perf_counter() - start
    start = time.perf_counter()
    depth = _depth_part(pred_dir, scene, absent, lambda f, m: report(0.9 + 0.1 * f, m))
    seconds["depth"] = time.perf_counter() - start
    report(1.0, "evaluation done")
    return EvalReport(
        config=config,
        seed=seed,
        mesh=mesh,
        rendering=rendering,
        depth=depth,
        absent=absent,
        notes=tuple(notes),
        seconds=seconds,
    )
