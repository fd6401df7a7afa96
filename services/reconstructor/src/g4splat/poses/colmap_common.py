"""pycolmap set-up shared by triangulation from known poses and SfM: SIFT extraction, the
matching and two-view verification options, and COLMAP's log level.

Callers get pycolmap from `load_pycolmap` when they run: it is a heavy native module.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from g4splat.poses.config import FeatureMatchingConfig


def load_pycolmap() -> Any:
    """The pycolmap module, with an install hint when it is missing."""
    try:
        import pycolmap
    except ImportError as err:
        raise ImportError("poses need pycolmap: pip install 'g4splat-reconstructor[geometry]' (pycolmap)") from err
    return pycolmap


def extract_sift(
    pycolmap: Any,
    database: Path,
    image_dir: Path,
    names: Sequence[str],
    config: FeatureMatchingConfig,
    *,
    camera_model: str,
    camera_mode: Any,
    focal_length_factor: float | None = None,
) -> None:
    """SIFT features of `names` (files in `image_dir`) into `database`, on the CPU.

    `focal_length_factor` times the longer image side is the focal length prior of images
    without EXIF focal length (None: COLMAP's 1.2).
    """
    reader = pycolmap.ImageReaderOptions()
    reader.camera_model = camera_model
    if focal_length_factor is not None:
        reader.default_focal_length_factor = focal_length_factor
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.max_image_size = config.max_image_size
    extraction.num_threads = config.num_threads
    extraction.sift.max_num_features = config.max_num_features
    extraction.sift.peak_threshold = config.peak_threshold
    pycolmap.extract_features(
        database,
        image_dir,
        image_names=list(names),
        camera_mode=camera_mode,
        reader_options=reader,
        extraction_options=extraction,
        device=pycolmap.Device.cpu,
    )


def matching_options(pycolmap: Any, config: FeatureMatchingConfig, seed: int) -> tuple[Any, Any]:
    """(FeatureMatchingOptions, TwoViewGeometryOptions) for `config`, RANSAC seeded."""
    matching = pycolmap.FeatureMatchingOptions()
    matching.num_threads = config.num_threads
    matching.sift.max_ratio = config.max_ratio
    matching.guided_matching = config.guided_matching
    verification = pycolmap.TwoViewGeometryOptions()
    verification.min_num_inliers = config.min_num_inliers
    verification.ransac.random_seed = seed
    return matching, verification


@contextlib.contextmanager
def quiet_colmap(pycolmap: Any) -> Iterator[None]:
    """COLMAP logs every step at INFO to stderr; keep warnings and errors only."""
    previous = pycolmap.logging.minloglevel
    pycolmap.logging.minloglevel = int(pycolmap.logging.WARNING)
    try:
        yield
    finally:
        pycolmap.logging.minloglevel = previous
