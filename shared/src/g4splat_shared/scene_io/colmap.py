"""Read and write COLMAP sparse models (text or binary) as our `Camera` type.

Pixel convention: COLMAP puts the centre of the top-left pixel at (0.5, 0.5), our `Camera.K`
(OpenCV) at (0, 0). Principal points and keypoints are shifted by 0.5 px on read and write, so
that a point projected with `Camera.K` lands on the keypoint COLMAP stored for it.

Each image gets its own `Camera` (intrinsics + pose); on write, images with identical
intrinsics share one COLMAP camera, stored with the simplest model that represents it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from g4splat_shared.camera import Camera
from g4splat_shared.scene_io.colmap_binary import read_binary_model, write_binary_model
from g4splat_shared.scene_io.colmap_records import (
    COLMAP_PIXEL_OFFSET,
    CameraRecord,
    ImageRecord,
    ModelRecords,
    PointTable,
    camera_from_records,
    camera_record_for,
    pose_vectors,
)
from g4splat_shared.scene_io.colmap_text import read_text_model, write_text_model


@dataclass(frozen=True)
class SparsePoints:
    """Sparse 3D points of an SfM model.

    Attributes:
        xyz: [N, 3] float64 world points.
        rgb: [N, 3] uint8 colours.
        error: [N] float64 mean reprojection error in pixels (0 when unknown).
        ids: [N] int64 COLMAP point3D ids.
    """

    xyz: np.ndarray
    rgb: np.ndarray
    error: np.ndarray
    ids: np.ndarray

    def __post_init__(self) -> None:
        xyz = np.asarray(self.xyz, dtype=np.float64).reshape(-1, 3)
        n = len(xyz)
        rgb = np.asarray(self.rgb, dtype=np.uint8).reshape(-1, 3)
        error = np.asarray(self.error, dtype=np.float64).reshape(-1)
        ids = np.asarray(self.ids, dtype=np.int64).reshape(-1)
        if len(rgb) != n or len(error) != n or len(ids) != n:
            raise ValueError(
                f"SparsePoints columns differ in length: xyz {n}, rgb {len(rgb)}, "
                f"error {len(error)}, ids {len(ids)}"
            )
        if len(np.unique(ids)) != n:
            raise ValueError("SparsePoints ids must be unique")
        for name, value in (("xyz", xyz), ("rgb", rgb), ("error", error), ("ids", ids)):
            object.__setattr__(self, name, value)

    def __len__(self) -> int:
        return len(self.ids)

    @staticmethod
    def empty() -> SparsePoints:
        return SparsePoints(
            xyz=np.zeros((0, 3)), rgb=np.zeros((0, 3), np.uint8), error=np.zeros(0),
            ids=np.zeros(0, np.int64),
        )


@dataclass(frozen=True)
class ColmapModel:
    """A COLMAP model in our conventions.

    Attributes:
        cameras: one per registered image, sorted by image name; `Camera.name` is the name.
        points: the sparse points.
        observations: image name -> [M] int64 ids of the points seen in that image (keypoints
            without a 3D point are dropped); every image has an entry, possibly empty.
        keypoints: image name -> [M, 2] float64 pixel coordinates of those observations, OpenCV
            convention (pixel centres at integers), in the image as stored (distorted).
    """

    cameras: list[Camera]
    points: SparsePoints
    observations: dict[str, np.ndarray]
    keypoints: dict[str, np.ndarray]

    def camera(self, name: str) -> Camera:
        for cam in self.cameras:
            if cam.name == name:
                return cam
        raise KeyError(f"no camera for image {name!r}")


def _model_folder_kind(folder: Path) -> str:
    if (folder / "cameras.bin").exists() and (folder / "images.bin").exists():
        return "bin"
    if (folder / "cameras.txt").exists() and (folder / "images.txt").exists():
        return "txt"
    raise ValueError(
        f"{folder} is not a COLMAP model: expected cameras.bin + images.bin (+ points3D.bin) "
        "or cameras.txt + images.txt (+ points3D.txt)"
    )


def is_colmap_model(folder: Path) -> bool:
    """Whether `folder` holds a COLMAP model in either format."""
    try:
        _model_folder_kind(Path(folder))
    except ValueError:
        return False
    return True


def read_colmap_model(folder: Path) -> ColmapModel:
    """Read `folder`/{cameras,images,points3D}.{bin,txt}; binary wins when both exist.

    points3D may be missing (an empty `SparsePoints` is returned). Raises ValueError for a
    folder without a model, an unsupported camera model, or an image naming a missing camera.
    """
    folder = Path(folder)
    kind = _model_folder_kind(folder)
    records = read_binary_model(folder) if kind == "bin" else read_text_model(folder)
    return _model_from_records(records, folder)


def _model_from_records(records: ModelRecords, folder: Path) -> ColmapModel:
    cameras_by_id = {c.camera_id: c for c in records.cameras}
    cameras, observations, keypoints = [], {}, {}
    for image in sorted(records.images, key=lambda im: im.name):
        if image.camera_id not in cameras_by_id:
            raise ValueError(
                f"{folder}: image {image.name!r} uses unknown camera {image.camera_id}"
            )
        if image.name in observations:
            raise ValueError(f"{folder}: image name {image.name!r} appears twice")
        cameras.append(camera_from_records(cameras_by_id[image.camera_id], image))
        seen = image.point3d_ids >= 0
        observations[image.name] = image.point3d_ids[seen].astype(np.int64)
        keypoints[image.name] = image.xys[seen].astype(np.float64) - COLMAP_PIXEL_OFFSET
    pts = records.points
    points = SparsePoints(xyz=pts.xyz, rgb=pts.rgb, error=pts.error, ids=pts.ids)
    return ColmapModel(
        cameras=cameras, points=points, observations=observations, keypoints=keypoints
    )


def _records_for(
    cameras: Sequence[Camera],
    points: SparsePoints | None,
    observations: dict[str, np.ndarray] | None,
    keypoints: dict[str, np.ndarray] | None,
) -> ModelRecords:
    if (observations is None) != (keypoints is None):
        raise ValueError("observations and keypoints must be given together")
    observations = observations or {}
    keypoints = keypoints or {}
    points = points if points is not None else SparsePoints.empty()
    ordered = sorted(cameras, key=lambda c: c.name)
    names = [c.name for c in ordered]
    if any(not n for n in names):
        raise ValueError("every camera needs a name (its image file name) to be written to COLMAP")
    if len(set(names)) != len(names):
        raise ValueError("camera names must be unique")
    unknown = set(observations) - set(names)
    if unknown:
        raise ValueError(f"observations for images without a camera: {sorted(unknown)[:5]}")

    camera_records: list[CameraRecord] = []
    camera_ids: dict[tuple[object, ...], int] = {}
    image_records: list[ImageRecord] = []
    index_of_point = {int(pid): i for i, pid in enumerate(points.ids.tolist())}
    tracks: list[list[tuple[int, int]]] = [[] for _ in range(len(points))]
    for image_id, cam in enumerate(ordered, start=1):
        record = camera_record_for(cam, camera_id=len(camera_records) + 1)
        key = (record.model, record.width, record.height, tuple(record.params.tolist()))
        if key not in camera_ids:
            camera_ids[key] = record.camera_id
            camera_records.append(record)
        obs = np.asarray(observations.get(cam.name, np.zeros(0)), dtype=np.int64).reshape(-1)
        kps = np.asarray(keypoints.get(cam.name, np.zeros((0, 2))), dtype=np.float64).reshape(-1, 2)
        if len(obs) != len(kps):
            raise ValueError(
                f"image {cam.name!r}: {len(obs)} observations but {len(kps)} keypoints"
            )
        for k, pid in enumerate(obs.tolist()):
            if pid not in index_of_point:
                raise ValueError(f"image {cam.name!r} observes point {pid}, which is not in points")
            tracks[index_of_point[pid]].append((image_id, k))
        qvec, tvec = pose_vectors(cam)
        image_records.append(
            ImageRecord(
                image_id=image_id,
                qvec=qvec,
                tvec=tvec,
                camera_id=camera_ids[key],
                name=cam.name,
                xys=kps + COLMAP_PIXEL_OFFSET,
                point3d_ids=obs,
            )
        )
    table = PointTable(
        ids=points.ids,
        xyz=points.xyz,
        rgb=points.rgb,
        error=points.error,
        tracks=[np.array(t, dtype=np.int64).reshape(-1, 2) for t in tracks],
    )
    return ModelRecords(cameras=camera_records, images=image_records, points=table)


def write_colmap_text(
    folder: Path,
    cameras: Sequence[Camera],
    points: SparsePoints | None = None,
    observations: dict[str, np.ndarray] | None = None,
    keypoints: dict[str, np.ndarray] | None = None,
) -> None:
    """Write cameras.txt, images.txt and points3D.txt into `folder` (created if needed).

    Args:
        cameras: one per image, each with a unique `name`; written sorted by name, image ids
            1..N in that order.
        points: sparse points (none when omitted).
        observations, keypoints: as in `ColmapModel`, given together; they fill the images'
            POINTS2D and the points' tracks.
    """
    write_text_model(Path(folder), _records_for(cameras, points, observations, keypoints))


def write_colmap_binary(
    folder: Path,
    cameras: Sequence[Camera],
    points: SparsePoints | None = None,
    observations: dict[str, np.ndarray] | None = None,
    keypoints: dict[str, np.ndarray] | None = None,
) -> None:
    """Write cameras.bin, images.bin and points3D.bin into `folder`; arguments as in
    `write_colmap_text`."""
    write_binary_model(Path(folder), _records_for(cameras, points, observations, keypoints))
