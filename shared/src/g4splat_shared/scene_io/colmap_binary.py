"""COLMAP's binary model format (cameras.bin, images.bin, points3D.bin), little-endian.

Layout, as written by COLMAP's `WriteCamerasBinary` / `WriteImagesBinary` /
`WritePoints3DBinary`:

- cameras.bin: uint64 count; per camera int32 id, int32 model id, uint64 width, uint64 height,
  float64 params[].
- images.bin: uint64 count; per image int32 id, float64 qvec[4], float64 tvec[3], int32 camera
  id, NUL-terminated name, uint64 point count, then (float64 x, float64 y, int64 point3D id)[].
- points3D.bin: uint64 count; per point uint64 id, float64 xyz[3], uint8 rgb[3], float64 error,
  uint64 track length, then (int32 image id, int32 point2D index)[].
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

import numpy as np
from g4splat_shared.atomic import atomic_write_bytes
from g4splat_shared.scene_io.colmap_records import (
    MODEL_IDS,
    PARAM_COUNTS,
    CameraRecord,
    ImageRecord,
    ModelRecords,
    PointTable,
    parse_model_id,
)

_U64 = struct.Struct("<Q")
_CAMERA_HEAD = struct.Struct("<iiQQ")
_IMAGE_HEAD = struct.Struct("<i4d3di")
_POINT_HEAD = struct.Struct("<Q3d3Bd")
_POINT2D = np.dtype([("x", "<f8"), ("y", "<f8"), ("id", "<i8")])
_TRACK = np.dtype([("image_id", "<i4"), ("point2d_idx", "<i4")])


class _Reader:
    """Sequential reads from a bytes buffer, with the file name in every error."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.data = path.read_bytes()
        self.pos = 0

    def unpack(self, fmt: struct.Struct) -> tuple[Any, ...]:
        if self.pos + fmt.size > len(self.data):
            raise ValueError(f"{self.path}: truncated at byte {self.pos}")
        values = fmt.unpack_from(self.data, self.pos)
        self.pos += fmt.size
        return values

    def array(self, dtype: np.dtype, count: int) -> np.ndarray:
        size = dtype.itemsize * count
        if self.pos + size > len(self.data):
            raise ValueError(f"{self.path}: truncated at byte {self.pos}")
        out = np.frombuffer(self.data, dtype=dtype, count=count, offset=self.pos).copy()
        self.pos += size
        return out

    def c_string(self) -> str:
        end = self.data.find(b"\0", self.pos)
        if end < 0:
            raise ValueError(f"{self.path}: unterminated image name at byte {self.pos}")
        text = self.data[self.pos : end].decode("utf-8")
        self.pos = end + 1
        return text


def read_cameras_binary(path: Path) -> list[CameraRecord]:
    reader = _Reader(path)
    (count,) = reader.unpack(_U64)
    records = []
    for _ in range(count):
        camera_id, model_id, width, height = reader.unpack(_CAMERA_HEAD)
        model = parse_model_id(model_id)
        params = reader.array(np.dtype("<f8"), PARAM_COUNTS[model])
        records.append(CameraRecord(camera_id, model, int(width), int(height), params))
    return records


def read_images_binary(path: Path) -> list[ImageRecord]:
    reader = _Reader(path)
    (count,) = reader.unpack(_U64)
    records = []
    for _ in range(count):
        head = reader.unpack(_IMAGE_HEAD)
        name = reader.c_string()
        (num_points,) = reader.unpack(_U64)
        points = reader.array(_POINT2D, num_points)
        records.append(
            ImageRecord(
                image_id=head[0],
                qvec=np.array(head[1:5]),
                tvec=np.array(head[5:8]),
                camera_id=head[8],
                name=name,
                xys=np.stack([points["x"], points["y"]], axis=1).astype(np.float64),
                point3d_ids=points["id"].astype(np.int64),
            )
        )
    return records


def read_points_binary(path: Path) -> PointTable:
    reader = _Reader(path)
    (count,) = reader.unpack(_U64)
    ids = np.empty(count, np.int64)
    xyz = np.empty((count, 3))
    rgb = np.empty((count, 3), np.uint8)
    error = np.empty(count)
    tracks = []
    for i in range(count):
        head = reader.unpack(_POINT_HEAD)
        ids[i] = head[0]
        xyz[i] = head[1:4]
        rgb[i] = head[4:7]
        error[i] = head[7]
        (length,) = reader.unpack(_U64)
        track = reader.array(_TRACK, length)
        tracks.append(np.stack([track["image_id"], track["point2d_idx"]], axis=1).astype(np.int64))
    return PointTable(ids=ids, xyz=xyz, rgb=rgb, error=error, tracks=tracks)


def read_binary_model(folder: Path) -> ModelRecords:
    """Records of `folder`/{cameras,images,points3D}.bin; points3D.bin may be absent."""
    points_path = folder / "points3D.bin"
    return ModelRecords(
        cameras=read_cameras_binary(folder / "cameras.bin"),
        images=read_images_binary(folder / "images.bin"),
        points=read_points_binary(points_path) if points_path.exists() else PointTable.empty(),
    )


def _cameras_bytes(cameras: list[CameraRecord]) -> bytes:
    out = bytearray(_U64.pack(len(cameras)))
    for c in cameras:
        out += _CAMERA_HEAD.pack(c.camera_id, MODEL_IDS[c.model], c.width, c.height)
        out += c.params.astype("<f8").tobytes()
    return bytes(out)


def _images_bytes(images: list[ImageRecord]) -> bytes:
    out = bytearray(_U64.pack(len(images)))
    for im in images:
        out += _IMAGE_HEAD.pack(im.image_id, *im.qvec.tolist(), *im.tvec.tolist(), im.camera_id)
        out += im.name.encode("utf-8") + b"\0"
        points = np.empty(len(im.point3d_ids), dtype=_POINT2D)
        points["x"], points["y"], points["id"] = im.xys[:, 0], im.xys[:, 1], im.point3d_ids
        out += _U64.pack(len(points)) + points.tobytes()
    return bytes(out)


def _points_bytes(points: PointTable) -> bytes:
    out = bytearray(_U64.pack(len(points.ids)))
    for pid, xyz, rgb, err, track in zip(
        points.ids.tolist(), points.xyz.tolist(), points.rgb.tolist(), points.error.tolist(),
        points.tracks,
    ):
        out += _POINT_HEAD.pack(pid, *xyz, *rgb, err)
        entries = np.empty(len(track), dtype=_TRACK)
        entries["image_id"], entries["point2d_idx"] = track[:, 0], track[:, 1]
        out += _U64.pack(len(entries)) + entries.tobytes()
    return bytes(out)


def write_binary_model(folder: Path, model: ModelRecords) -> None:
    """Write the three binary files, each atomically."""
    folder.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(folder / "cameras.bin", _cameras_bytes(model.cameras))
    atomic_write_bytes(folder / "images.bin", _images_bytes(model.images))
    atomic_write_bytes(folder / "points3D.bin", _points_bytes(model.points))
