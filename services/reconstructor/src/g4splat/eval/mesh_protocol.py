"""The two mesh protocols: which points of each mesh the surface metrics are computed on."""

from __future__ import annotations

from dataclasses import dataclass

from g4splat.eval.config import EvalConfig, MeshProtocol
from g4splat.eval.mesh_metrics import (
    DistanceMetrics,
    NormalMetrics,
    area_outside_box,
    distance_metrics,
    distance_metrics_from_neighbours,
    nearest_neighbours,
    normal_metrics,
    normal_metrics_from_neighbours,
)
from g4splat.eval.mesh_sampling import SurfaceMesh, sample_surface, voxel_downsample

_M_TO_CM = 100.0


@dataclass(frozen=True)
class MeshEvaluation:
    """Surface metrics of one protocol.

    Attributes:
        protocol: REFERENCE or SAMPLES.
        distances: accuracy / completeness / Chamfer / F-score.
        normals: normal accuracy / completeness / consistency.
        downsample_voxel_cm: vertex downsample voxel (REFERENCE), None for SAMPLES.
        samples_per_mesh: area-uniform samples per mesh (for normals only under REFERENCE).
        seed: seed of the samples; both meshes are sampled with it.
        area_outside_room_pct: share of the predicted mesh's area outside the ground truth's
            bounding box grown by `room_margin_m` (`area_outside_box`); the same under both
            protocols.
    """

    protocol: MeshProtocol
    distances: DistanceMetrics
    normals: NormalMetrics
    downsample_voxel_cm: float | None
    samples_per_mesh: int
    seed: int
    area_outside_room_pct: float


def evaluate_mesh_pair(
    pred: SurfaceMesh,
    gt: SurfaceMesh,
    protocol: MeshProtocol,
    config: EvalConfig,
    seed: int = 0,
) -> MeshEvaluation:
    """Surface metrics of `pred` against `gt` under one protocol.

    REFERENCE (the released G4Splat / MonoSDF code): distances and F-score on the mesh vertices
    after a `config.downsample_voxel_m` voxel downsample of each mesh; normals on
    `config.normal_samples` area-uniform samples of each. SAMPLES: `config.samples` area-uniform
    samples of each mesh for everything. Both meshes are sampled with the same seed, so a
    prediction equal to the ground truth scores exactly Chamfer 0 and F-score 100.

    Args:
        pred, gt: meshes in the same world frame, metres; each with a triangle of positive area.
        protocol: REFERENCE or SAMPLES (not BOTH; call once per member).
        config: thresholds and sample counts.
        seed: sampling seed.
    """
    outside = area_outside_box(
        pred.vertices, pred.triangles, gt.vertices.min(axis=0), gt.vertices.max(axis=0), config.room_margin_m
    )
    if protocol is MeshProtocol.REFERENCE:
        distances = distance_metrics(
            voxel_downsample(pred.vertices, config.downsample_voxel_m),
            voxel_downsample(gt.vertices, config.downsample_voxel_m),
            config.fscore_threshold_m,
        )
        pred_samples = sample_surface(pred, config.normal_samples, seed)
        gt_samples = sample_surface(gt, config.normal_samples, seed)
        normals = normal_metrics(
            pred_samples.points, pred_samples.normals, gt_samples.points, gt_samples.normals,
            config.fscore_threshold_m,
        )  # fmt: skip
        return MeshEvaluation(
            protocol=protocol,
            distances=distances,
            normals=normals,
            downsample_voxel_cm=config.downsample_voxel_m * _M_TO_CM,
            samples_per_mesh=config.normal_samples,
            seed=seed,
            area_outside_room_pct=outside,
        )
    if protocol is MeshProtocol.SAMPLES:
        pred_samples = sample_surface(pred, config.samples, seed)
        gt_samples = sample_surface(gt, config.samples, seed)
        # One search each way serves the distances and the normals.
        pred_to_gt = nearest_neighbours(pred_samples.points, gt_samples.points)
        gt_to_pred = nearest_neighbours(gt_samples.points, pred_samples.points)
        return MeshEvaluation(
            protocol=protocol,
            distances=distance_metrics_from_neighbours(
                pred_to_gt, gt_to_pred, config.fscore_threshold_m
            ),
            normals=normal_metrics_from_neighbours(
                pred_samples.normals, gt_samples.normals, pred_to_gt, gt_to_pred, config.fscore_threshold_m
            ),
            downsample_voxel_cm=None,
            samples_per_mesh=config.samples,
            seed=seed,
            area_outside_room_pct=outside,
        )
    raise ValueError(f"evaluate one protocol at a time, got {protocol.value!r}")
