"""Sparse points from images with known poses: COLMAP SIFT, exhaustive matching, triangulation.

The poses stay fixed; COLMAP's point triangulator builds tracks from the verified matches,
triangulates them, merges and completes tracks, and refines the points (not the cameras).
Matching is COLMAP's (global ratio test, then two-view RANSAC): restricting candidates to the
known epipolar lines instead finds many more matches on repetitive wallpaper, but most of them
wrong (a look-alike on the line), and every pair yields some even when the views do not overlap.
Everything COLMAP writes (database.db, the model) stays in the working folder, and a rerun with
the same views and settings reads the model back instead of matching again.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from g4splat_shared.atomic import atomic_write_json
from g4splat_shared.camera import Camera
from g4splat_shared.scene_io import SparsePoints

from g4splat.poses.colmap_common import extract_sift, matching_options, quiet_colmap
from g4splat.poses.config import TriangulationConfig
from g4splat.poses.views import PosedView

COLMAP_PIXEL_OFFSET = 0.5
"""COLMAP's pixel centres sit at half-integers, ours (OpenCV) at integers."""


@dataclass(frozen=True)
class TriangulatedPoints:
    """The result of `triangulate_known_poses`.

    Attributes:
        points: the 3D points with colours and mean reprojection errors (pixels).
        track_lengths: [N] number of images observing each point.
        observations: image name -> [M] ids of the points observed in that image.
        keypoints: image name -> [M, 2] pixel positions (OpenCV convention) of those observations.
    """

    points: SparsePoints
    track_lengths: np.ndarray
    observations: dict[str, np.ndarray]
    keypoints: dict[str, np.ndarray]

    def summary(self) -> dict[str, float]:
        n = len(self.points)
        return {
            "points": n,
            "mean_track_length": float(self.track_lengths.mean()) if n else 0.0,
            "mean_reprojection_error_px": float(self.points.error.mean()) if n else 0.0,
        }


def triangulate_known_poses(
    views: Sequence[PosedView],
    work_dir: Path,
    config: TriangulationConfig,
    *,
    seed: int = 0,
) -> TriangulatedPoints:
    """Triangulate points seen by `views`, whose cameras are fixed.

    Args:
        views: at least two pinhole views with distinct image names.
        work_dir: COLMAP's folder (database.db, images/, sparse/); reused when it holds a model
            made from the same views and settings.
        config: feature, matching and triangulation settings.
        seed: seeds COLMAP's RANSAC.
    Returns:
        The points; possibly few or none when the images share little texture.
    Raises:
        ValueError: fewer than two views, duplicate names, or a camera with lens distortion.
    """
    import pycolmap

    names = [v.name for v in views]
    if len(views) < 2:
        raise ValueError(f"triangulation needs at least two views, got {len(views)}")
    if len(set(names)) != len(names):
        raise ValueError("view names must be distinct")
    for view in views:
        if view.camera.distortion is not None and not view.camera.distortion.is_zero():
            raise ValueError(f"view {view.name!r} has lens distortion; undistort it first")

    work_dir = Path(work_dir)
    model_dir = work_dir / "sparse"
    inputs_file = work_dir / "inputs.json"
    inputs = _inputs_record(views, config, seed)
    if inputs_file.exists() and json.loads(inputs_file.read_text()) == inputs and (model_dir / "images.bin").exists():
        return _filter_tracks(_read_result(pycolmap.Reconstruction(str(model_dir))), config.min_track_length)

    for stale in (work_dir / "database.db", work_dir / "images", model_dir, inputs_file):
        if stale.is_dir():
            shutil.rmtree(stale)
        elif stale.exists():
            stale.unlink()
    image_dir = work_dir / "images"
    image_dir.mkdir(parents=True)
    for view in views:
        (image_dir / view.name).symlink_to(Path(view.image_path).resolve())

    database = work_dir / "database.db"
    with quiet_colmap(pycolmap):
        pycolmap.set_random_seed(seed)
        extract_sift(
            pycolmap,
            database,
            image_dir,
            names,
            config,
            camera_model="PINHOLE",
            camera_mode=pycolmap.CameraMode.PER_IMAGE,
        )
        matching, verification = matching_options(pycolmap, config, seed)
        pycolmap.match_exhaustive(
            database, matching_options=matching, verification_options=verification, device=pycolmap.Device.cpu
        )
        reconstruction = _posed_reconstruction(pycolmap, database, {v.name: v.camera for v in views})
        options = pycolmap.IncrementalPipelineOptions()
        # Sparse views: most points are seen by two images only, so two-view tracks must count.
        options.triangulation.ignore_two_view_tracks = False
        options.triangulation.min_angle = config.min_triangulation_angle
        options.triangulation.random_seed = seed
        options.mapper.filter_max_reproj_error = config.max_reprojection_error
        options.mapper.filter_min_tri_angle = config.min_triangulation_angle
        options.num_threads = config.num_threads
        options.random_seed = seed
        model_dir.mkdir()
        result = pycolmap.triangulate_points(reconstruction, database, image_dir, model_dir, options=options)
    atomic_write_json(inputs_file, inputs)
    return _filter_tracks(_read_result(result), config.min_track_length)


def _posed_reconstruction(pycolmap, database: Path, cameras: dict[str, Camera]):
    """A COLMAP reconstruction with our fixed poses and intrinsics, ids as in `database`."""
    reconstruction = pycolmap.Reconstruction()
    with pycolmap.Database.open(database) as db:
        for record in db.read_all_images():
            cam = cameras[record.name]
            colmap_camera = db.read_camera(record.camera_id)
            colmap_camera.params = [cam.fx, cam.fy, cam.cx + COLMAP_PIXEL_OFFSET, cam.cy + COLMAP_PIXEL_OFFSET]
            db.update_camera(colmap_camera)
            reconstruction.add_camera_with_trivial_rig(colmap_camera)
            image = pycolmap.Image(name=record.name, camera_id=record.camera_id, image_id=record.image_id)
            reconstruction.add_image_with_trivial_frame(image, pycolmap.Rigid3d(cam.world_to_camera[:3, :]))
    return reconstruction


def _read_result(reconstruction) -> TriangulatedPoints:
    ids = sorted(reconstruction.points3D.keys())
    pts = [reconstruction.points3D[i] for i in ids]
    points = SparsePoints(
        xyz=np.array([p.xyz for p in pts]).reshape(-1, 3),
        rgb=np.array([p.color for p in pts], dtype=np.uint8).reshape(-1, 3),
        error=np.array([p.error for p in pts], dtype=np.float64),
        ids=np.array(ids, dtype=np.int64),
    )
    observations: dict[str, np.ndarray] = {}
    keypoints: dict[str, np.ndarray] = {}
    for image in reconstruction.images.values():
        seen = [p for p in image.points2D if p.has_point3D()]
        observations[image.name] = np.array([p.point3D_id for p in seen], dtype=np.int64)
        keypoints[image.name] = np.array([p.xy for p in seen], dtype=np.float64).reshape(-1, 2) - COLMAP_PIXEL_OFFSET
    lengths = np.array([p.track.length() for p in pts], dtype=np.int64)
    return TriangulatedPoints(points=points, track_lengths=lengths, observations=observations, keypoints=keypoints)


def _filter_tracks(result: TriangulatedPoints, min_track_length: int) -> TriangulatedPoints:
    keep = result.track_lengths >= min_track_length
    if keep.all():
        return result
    p = result.points
    kept_ids = set(p.ids[keep].tolist())
    points = SparsePoints(xyz=p.xyz[keep], rgb=p.rgb[keep], error=p.error[keep], ids=p.ids[keep])
    observations, keypoints = {}, {}
    for name, ids in result.observations.items():
        mask = np.array([i in kept_ids for i in ids.tolist()], dtype=bool)
        observations[name] = ids[mask]
        keypoints[name] = result.keypoints[name][mask]
    return TriangulatedPoints(points, result.track_lengths[keep], observations, keypoints)


def _inputs_record(views: Sequence[PosedView], config: TriangulationConfig, seed: int) -> dict:
    return {
        "seed": seed,
        "config": config.model_dump(mode="json"),
        "views": [
            {
                "name": v.name,
                "image": str(Path(v.image_path).resolve()),
                "K": np.round(v.camera.K, 9).tolist(),
                "world_to_camera": np.round(v.camera.world_to_camera, 9).tolist(),
            }
            for v in views
        ],
    }
