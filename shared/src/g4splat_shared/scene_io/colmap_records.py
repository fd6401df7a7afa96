"""COLMAP model records as stored in the files, and their conversion to our `Camera`.

The records keep COLMAP's own conventions (1-based ids, quaternions in (w, x, y, z) order,
pixel centres at half-integers) so that the text and binary codecs stay literal translations
of the file formats. Only `camera_from_records` and `camera_record_for` cross conventions:

- COLMAP puts the centre of the top-left pixel at (0.5, 0.5); our `Camera.K` puts it at (0, 0)
  (OpenCV). A principal point or keypoint in a COLMAP file is therefore 0.5 px larger on each
  axis than the same quantity in our convention.
- COLMAP's `cam_from_world` pose (qvec, tvec) is exactly our `world_to_camera`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from g4splat_shared.camera import (
    Camera,
    CameraModel,
    Distortion,
    quaternion_to_rotation,
    rotation_to_quaternion,
)

COLMAP_PIXEL_OFFSET = 0.5
"""Added to our pixel coordinates (OpenCV convention) to get COLMAP's."""

MODEL_IDS: dict[CameraModel, int] = {
    CameraModel.SIMPLE_PINHOLE: 0,
    CameraModel.PINHOLE: 1,
    CameraModel.SIMPLE_RADIAL: 2,
    CameraModel.RADIAL: 3,
    CameraModel.OPENCV: 4,
    CameraModel.FULL_OPENCV: 6,
}
MODELS_BY_ID: dict[int, CameraModel] = {v: k for k, v in MODEL_IDS.items()}
UNSUPPORTED_MODEL_NAMES: dict[int, str] = {
    5: "OPENCV_FISHEYE",
    7: "FOV",
    8: "SIMPLE_RADIAL_FISHEYE",
    9: "RADIAL_FISHEYE",
    10: "THIN_PRISM_FISHEYE",
    11: "RAD_TAN_THIN_PRISM_FISHEYE",
}
PARAM_COUNTS: dict[CameraModel, int] = {
    CameraModel.SIMPLE_PINHOLE: 3,
    CameraModel.PINHOLE: 4,
    CameraModel.SIMPLE_RADIAL: 4,
    CameraModel.RADIAL: 5,
    CameraModel.OPENCV: 8,
    CameraModel.FULL_OPENCV: 12,
}


@dataclass(frozen=True)
class CameraRecord:
    """One line of cameras.txt: params in COLMAP's order and pixel convention."""

    camera_id: int
    model: CameraModel
    width: int
    height: int
    params: np.ndarray

    def __post_init__(self) -> None:
        params = np.asarray(self.params, dtype=np.float64).reshape(-1)
        if params.size != PARAM_COUNTS[self.model]:
            raise ValueError(
                f"COLMAP camera {self.camera_id}: {self.model.value} takes "
                f"{PARAM_COUNTS[self.model]} parameters, got {params.size}"
            )
        object.__setattr__(self, "params", params)


@dataclass(frozen=True)
class ImageRecord:
    """One image of images.txt.

    Attributes:
        qvec: [4] world-to-camera rotation as a quaternion (w, x, y, z).
        tvec: [3] world-to-camera translation.
        xys: [M, 2] keypoints in COLMAP's pixel convention.
        point3d_ids: [M] int64 ids of the observed 3D points, -1 for an unmatched keypoint.
    """

    image_id: int
    qvec: np.ndarray
    tvec: np.ndarray
    camera_id: int
    name: str
    xys: np.ndarray
    point3d_ids: np.ndarray


@dataclass(frozen=True)
class PointTable:
    """points3D as columns.

    Attributes:
        ids: [N] int64; xyz: [N, 3] float64; rgb: [N, 3] uint8; error: [N] float64;
        tracks: N arrays [L, 2] int64 of (image_id, point2D_idx).
    """

    ids: np.ndarray
    xyz: np.ndarray
    rgb: np.ndarray
    error: np.ndarray
    tracks: list[np.ndarray]

    @staticmethod
    def empty() -> PointTable:
        return PointTable(
            ids=np.zeros(0, np.int64),
            xyz=np.zeros((0, 3)),
            rgb=np.zeros((0, 3), np.uint8),
            error=np.zeros(0),
            tracks=[],
        )


@dataclass(frozen=True)
class ModelRecords:
    cameras: list[CameraRecord]
    images: list[ImageRecord]
    points: PointTable


def parse_model_name(name: str) -> CameraModel:
    try:
        return CameraModel(name)
    except ValueError:
        supported = ", ".join(m.value for m in MODEL_IDS)
        raise ValueError(
            f"unsupported COLMAP camera model {name!r} (supported: {supported})"
        ) from None


def parse_model_id(model_id: int) -> CameraModel:
    if model_id in MODELS_BY_ID:
        return MODELS_BY_ID[model_id]
    return parse_model_name(UNSUPPORTED_MODEL_NAMES.get(model_id, f"model id {model_id}"))


def camera_from_records(camera: CameraRecord, image: ImageRecord) -> Camera:
    """Our `Camera` for `image` taken with `camera` (principal point moved by -0.5 px)."""
    p = camera.params.tolist()
    model = camera.model
    if model in (CameraModel.SIMPLE_PINHOLE, CameraModel.SIMPLE_RADIAL, CameraModel.RADIAL):
        fx = fy = p[0]
        cx, cy = p[1], p[2]
    else:
        fx, fy, cx, cy = p[0], p[1], p[2], p[3]
    if model == CameraModel.SIMPLE_RADIAL:
        distortion = Distortion(k1=p[3])
    elif model == CameraModel.RADIAL:
        distortion = Distortion(k1=p[3], k2=p[4])
    elif model == CameraModel.OPENCV:
        distortion = Distortion(k1=p[4], k2=p[5], p1=p[6], p2=p[7])
    elif model == CameraModel.FULL_OPENCV:
        if any(p[9:12]):
            raise ValueError(
                f"COLMAP camera {camera.camera_id}: FULL_OPENCV with a rational term "
                f"(k4, k5, k6 = {p[9:12]}) is not supported"
            )
        distortion = Distortion(k1=p[4], k2=p[5], p1=p[6], p2=p[7], k3=p[8])
    else:
        distortion = None
    if distortion is not None and distortion.is_zero():
        distortion = None
    K = np.array(
        [
            [fx, 0.0, cx - COLMAP_PIXEL_OFFSET],
            [0.0, fy, cy - COLMAP_PIXEL_OFFSET],
            [0.0, 0.0, 1.0],
        ]
    )
    w2c = np.eye(4)
    w2c[:3, :3] = quaternion_to_rotation(image.qvec)
    w2c[:3, 3] = image.tvec
    return Camera(
        K=K,
        width=camera.width,
        height=camera.height,
        world_to_camera=w2c,
        name=image.name,
        distortion=distortion,
    )


def simplest_model(camera: Camera) -> CameraModel:
    """The COLMAP model with the fewest parameters that represents `camera` exactly."""
    K = camera.K
    if K[0, 1] != 0.0 or K[1, 0] != 0.0 or not np.array_equal(K[2], [0.0, 0.0, 1.0]):
        raise ValueError(f"camera {camera.name!r}: COLMAP cannot store a skewed K {K.tolist()}")
    d = camera.distortion or Distortion()
    square = camera.fx == camera.fy
    if d.is_zero():
        return CameraModel.SIMPLE_PINHOLE if square else CameraModel.PINHOLE
    if square and d.p1 == 0.0 and d.p2 == 0.0 and d.k3 == 0.0:
        return CameraModel.SIMPLE_RADIAL if d.k2 == 0.0 else CameraModel.RADIAL
    return CameraModel.OPENCV if d.k3 == 0.0 else CameraModel.FULL_OPENCV


def camera_record_for(camera: Camera, camera_id: int) -> CameraRecord:
    """The COLMAP camera line for `camera`'s intrinsics (principal point moved by +0.5 px)."""
    model = simplest_model(camera)
    d = camera.distortion or Distortion()
    cx = camera.cx + COLMAP_PIXEL_OFFSET
    cy = camera.cy + COLMAP_PIXEL_OFFSET
    params = {
        CameraModel.SIMPLE_PINHOLE: [camera.fx, cx, cy],
        CameraModel.PINHOLE: [camera.fx, camera.fy, cx, cy],
        CameraModel.SIMPLE_RADIAL: [camera.fx, cx, cy, d.k1],
        CameraModel.RADIAL: [camera.fx, cx, cy, d.k1, d.k2],
        CameraModel.OPENCV: [camera.fx, camera.fy, cx, cy, d.k1, d.k2, d.p1, d.p2],
        CameraModel.FULL_OPENCV: [camera.fx, camera.fy, cx, cy, d.k1, d.k2, d.p1, d.p2, d.k3,
                                  0.0, 0.0, 0.0],
    }[model]
    return CameraRecord(camera_id, model, camera.width, camera.height, np.array(params))


def pose_vectors(camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """(qvec [4] (w, x, y, z), tvec [3]) of `camera.world_to_camera`."""
    return rotation_to_quaternion(camera.R), camera.t.copy()
