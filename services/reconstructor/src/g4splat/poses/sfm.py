"""Poses of unposed images by structure from motion: COLMAP (pycolmap) SIFT features,
exhaustive or sequential + loop-closure matching, incremental mapping; the best model wins.

Mapping runs `mapping_attempts` times with different seeds; the model with most registered
images and then the lowest reprojection error is kept. COLMAP's files (database.db, pairs.txt,
sparse/<attempt>/<k>/) stay in the working folder, and a rerun with the same images and
settings reads the model back instead of mapping again.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np
from g4splat_shared.atomic import atomic_write_json, atomic_write_text
from g4splat_shared.scene_io import ColmapModel, oriented_size, read_colmap_model

from g4splat.poses.colmap_common import extract_sift, load_pycolmap, matching_options, quiet_colmap
from g4splat.poses.config import SfmConfig
from g4splat.poses.image_pairs import loop_closure_pairs, sequential_pairs, word_signatures


class MatchingMode(str, Enum):
    """Which pairs are matched: all of them, or neighbours in capture order plus loop closures."""

    EXHAUSTIVE = "exhaustive"
    SEQUENTIAL = "sequential"


@dataclass(frozen=True)
class SfmResult:
    """The best model COLMAP reconstructed.

    Attributes:
        model: cameras of the registered images (as estimated, lens distortion included),
            sparse points, and per image the observed point ids and their keypoints (pixels of
            the input image, OpenCV convention).
        image_names: every input image, in the order given.
        matching: how pairs were chosen; pairs: how many were matched.
        models: how many separate models the winning mapping attempt made (one is kept).
    """

    model: ColmapModel
    image_names: tuple[str, ...]
    matching: MatchingMode
    pairs: int
    models: int

    @property
    def registered(self) -> list[str]:
        """Registered image names, in input order."""
        posed = {c.name for c in self.model.cameras}
        return [n for n in self.image_names if n in posed]

    @property
    def unregistered(self) -> list[str]:
        posed = {c.name for c in self.model.cameras}
        return [n for n in self.image_names if n not in posed]

    def summary(self) -> dict[str, Any]:
        points = self.model.points
        return {
            "images": len(self.image_names),
            "registered": len(self.registered),
            "unregistered": self.unregistered,
            "models": self.models,
            "matching": self.matching.value,
            "pairs": self.pairs,
            "points": len(points),
            "mean_reprojection_error_px": float(points.error.mean()) if len(points) else 0.0,
            "focal_px": sorted({round(c.fx, 1) for c in self.model.cameras}),
        }


def matching_mode(count: int, config: SfmConfig) -> MatchingMode:
    return MatchingMode.EXHAUSTIVE if count <= config.exhaustive_max_images else MatchingMode.SEQUENTIAL


def run_sfm(
    image_dir: Path,
    names: Sequence[str],
    work_dir: Path,
    config: SfmConfig,
    *,
    seed: int = 0,
) -> SfmResult | None:
    """Estimate cameras for the images `names` (files in `image_dir`, in capture order).

    Args:
        image_dir: folder of upright images.
        names: at least two distinct file names; their order is the capture order that
            sequential matching follows.
        work_dir: COLMAP's folder; reused when it holds a model made from the same inputs.
        config: features, matching, mapping.
        seed: seeds COLMAP's RANSAC and mapper and the retrieval vocabulary.
    Returns:
        The best model, or None when COLMAP could not initialise any (too little overlap
        or texture). Fewer registered images than wanted is the caller's decision.
    Raises:
        ValueError: fewer than two images, or duplicate names.
    """
    names = list(names)
    if len(names) < 2:
        raise ValueError(f"SfM needs at least two images, got {len(names)}")
    if len(set(names)) != len(names):
        raise ValueError("image names must be distinct")
    image_dir, work_dir = Path(image_dir), Path(work_dir)
    work_dir.mkdir(parents=True, exist_ok=True)
    mode = matching_mode(len(names), config)
    record_file = work_dir / "inputs.json"
    record = _inputs_record(image_dir, names, config, seed)
    result_file = work_dir / "result.json"
    if record_file.exists() and result_file.exists() and json.loads(record_file.read_text()) == record:
        return _read_back(work_dir, names, mode, json.loads(result_file.read_text()))

    for stale in ("database.db", "pairs.txt", "sparse", "inputs.json", "result.json"):
        path = work_dir / stale
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()
    pycolmap = load_pycolmap()
    database = work_dir / "database.db"
    sparse = work_dir / "sparse"
    sparse.mkdir()
    with quiet_colmap(pycolmap):
        pycolmap.set_random_seed(seed)
        extract_sift(
            pycolmap,
            database,
            image_dir,
            names,
            config,
            camera_model=config.camera_model.value,
            camera_mode=_camera_mode(pycolmap, image_dir, names, config),
            focal_length_factor=config.focal_length_factor,
        )
        pairs = _match(pycolmap, database, names, mode, config, seed, work_dir / "pairs.txt")
        candidates = []
        for attempt in range(config.mapping_attempts):
            output = sparse / str(attempt)
            output.mkdir()
            options = _mapping_options(pycolmap, config, len(names), seed + attempt)
            models = pycolmap.incremental_mapping(database, image_dir, output, options=options)
            candidates += [(_score(model), f"{attempt}/{k}", len(models)) for k, model in models.items()]
    atomic_write_json(record_file, record)
    best = max(candidates, default=None, key=lambda c: c[0])
    result = {"best": best[1] if best else None, "models": best[2] if best else 0, "pairs": pairs}
    atomic_write_json(result_file, result)
    return _read_back(work_dir, names, mode, result)


def _camera_mode(pycolmap: Any, image_dir: Path, names: Sequence[str], config: SfmConfig) -> Any:
    if not config.shared_intrinsics:
        return pycolmap.CameraMode.PER_IMAGE
    sizes = {oriented_size(image_dir / n) for n in names}
    return pycolmap.CameraMode.SINGLE if len(sizes) == 1 else pycolmap.CameraMode.AUTO


def _match(
    pycolmap: Any,
    database: Path,
    names: Sequence[str],
    mode: MatchingMode,
    config: SfmConfig,
    seed: int,
    pairs_file: Path,
) -> int:
    """Match and verify pairs in `database`; returns how many pairs were matched."""
    matching, verification = matching_options(pycolmap, config, seed)
    if mode is MatchingMode.EXHAUSTIVE:
        pycolmap.match_exhaustive(
            database, matching_options=matching, verification_options=verification, device=pycolmap.Device.cpu
        )
        return len(names) * (len(names) - 1) // 2
    pairs = sequential_pairs(len(names), config.sequential_overlap, config.quadratic_overlap)
    if config.loop_detection:
        signatures = word_signatures(_descriptors(pycolmap, database, names), config.vocabulary_size, seed)
        pairs |= loop_closure_pairs(signatures, config.loop_detection_period, config.loop_detection_num_images)
    atomic_write_text(pairs_file, "".join(f"{names[i]} {names[j]}\n" for i, j in sorted(pairs)))
    pairing = pycolmap.ImportedPairingOptions()
    pairing.match_list_path = pairs_file
    pycolmap.match_image_pairs(
        database,
        matching_options=matching,
        pairing_options=pairing,
        verification_options=verification,
        device=pycolmap.Device.cpu,
    )
    return len(pairs)


def _descriptors(pycolmap: Any, database: Path, names: Sequence[str]) -> list[np.ndarray]:
    with pycolmap.Database.open(database) as db:
        ids = {image.name: image.image_id for image in db.read_all_images()}
        return [np.asarray(db.read_descriptors(ids[n]).data) for n in names]


def _mapping_options(pycolmap: Any, config: SfmConfig, count: int, seed: int) -> Any:
    options = pycolmap.IncrementalPipelineOptions()
    options.min_num_matches = config.min_num_matches
    # COLMAP's default (10) would discard every model of a small capture.
    options.min_model_size = min(config.min_registered_images, count)
    options.mapper.filter_max_reproj_error = config.max_reprojection_error
    options.mapper.filter_min_tri_angle = config.min_triangulation_angle
    options.triangulation.min_angle = config.min_triangulation_angle
    options.num_threads = config.num_threads
    options.random_seed = seed
    options.mapper.random_seed = seed
    options.triangulation.random_seed = seed
    return options


def _score(model: Any) -> tuple[int, float]:
    """Larger is better: most registered images, then the lowest mean reprojection error."""
    return model.num_reg_images(), -model.compute_mean_reprojection_error()


def _read_back(work_dir: Path, names: Sequence[str], mode: MatchingMode, result: dict[str, Any]) -> SfmResult | None:
    if result["best"] is None:
        return None
    model = read_colmap_model(work_dir / "sparse" / result["best"])
    return SfmResult(
        model=model, image_names=tuple(names), matching=mode, pairs=result["pairs"], models=result["models"]
    )


def _inputs_record(image_dir: Path, names: Sequence[str], config: SfmConfig, seed: int) -> dict[str, Any]:
    files = [image_dir / n for n in names]
    return {
        "seed": seed,
        "config": config.model_dump(mode="json"),
        "images": [[str(p.resolve()), p.stat().st_size, p.stat().st_mtime_ns] for p in files],
    }
