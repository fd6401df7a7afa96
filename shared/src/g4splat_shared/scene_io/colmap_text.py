"""COLMAP's text model format (cameras.txt, images.txt, points3D.txt), read and written as is.

Floats are written with Python's shortest round-trip representation, so a write-read cycle
returns the same float64 values bit for bit.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
from g4splat_shared.atomic import atomic_write_text
from g4splat_shared.scene_io.colmap_records import (
    CameraRecord,
    ImageRecord,
    ModelRecords,
    PointTable,
    parse_model_name,
)


def _data_lines(path: Path) -> Iterator[tuple[int, str]]:
    """(line number, text) of every line that is not a comment, blank lines included."""
    with open(path, encoding="utf-8") as fh:
        for number, line in enumerate(fh, start=1):
            text = line.rstrip("\r\n")
            if not text.lstrip().startswith("#"):
                yield number, text


def _fmt(values: np.ndarray) -> str:
    return " ".join(repr(float(v)) for v in np.asarray(values).reshape(-1))


def read_cameras_text(path: Path) -> list[CameraRecord]:
    records = []
    for number, line in _data_lines(path):
        fields = line.split()
        if not fields:
            continue
        if len(fields) < 4:
            raise ValueError(f"{path}:{number}: expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]")
        records.append(
            CameraRecord(
                camera_id=int(fields[0]),
                model=parse_model_name(fields[1]),
                width=int(fields[2]),
                height=int(fields[3]),
                params=np.array([float(v) for v in fields[4:]]),
            )
        )
    return records


def read_images_text(path: Path) -> list[ImageRecord]:
    records = []
    lines = _data_lines(path)
    for number, line in lines:
        if not line.strip():
            continue
        # The name is the rest of the line: COLMAP allows spaces in image names.
        fields = line.strip().split(maxsplit=9)
        if len(fields) != 10:
            raise ValueError(
                f"{path}:{number}: expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME"
            )
        _, points_line = next(lines, (number + 1, ""))
        values = points_line.split()
        if len(values) % 3:
            raise ValueError(
                f"{path}:{number + 1}: POINTS2D must come in (X, Y, POINT3D_ID) triples"
            )
        triples = np.array(values, dtype=np.float64).reshape(-1, 3)
        records.append(
            ImageRecord(
                image_id=int(fields[0]),
                qvec=np.array(fields[1:5], dtype=np.float64),
                tvec=np.array(fields[5:8], dtype=np.float64),
                camera_id=int(fields[8]),
                name=fields[9],
                xys=triples[:, :2].copy(),
                point3d_ids=np.array(values[2::3], dtype=np.int64),
            )
        )
    return records


def read_points_text(path: Path) -> PointTable:
    ids, xyz, rgb, error, tracks = [], [], [], [], []
    for number, line in _data_lines(path):
        fields = line.split()
        if not fields:
            continue
        if len(fields) < 8 or (len(fields) - 8) % 2:
            raise ValueError(f"{path}:{number}: expected POINT3D_ID X Y Z R G B ERROR TRACK[]")
        ids.append(int(fields[0]))
        xyz.append([float(v) for v in fields[1:4]])
        rgb.append([int(v) for v in fields[4:7]])
        error.append(float(fields[7]))
        tracks.append(np.array(fields[8:], dtype=np.int64).reshape(-1, 2))
    return PointTable(
        ids=np.array(ids, dtype=np.int64),
        xyz=np.array(xyz, dtype=np.float64).reshape(-1, 3),
        rgb=np.array(rgb, dtype=np.uint8).reshape(-1, 3),
        error=np.array(error, dtype=np.float64),
        tracks=tracks,
    )


def read_text_model(folder: Path) -> ModelRecords:
    """Records of `folder`/{cameras,images,points3D}.txt; points3D.txt may be absent."""
    points_path = folder / "points3D.txt"
    return ModelRecords(
        cameras=read_cameras_text(folder / "cameras.txt"),
        images=read_images_text(folder / "images.txt"),
        points=read_points_text(points_path) if points_path.exists() else PointTable.empty(),
    )


def write_text_model(folder: Path, model: ModelRecords) -> None:
    """Write the three text files, each atomically."""
    folder.mkdir(parents=True, exist_ok=True)
    cams = [
        "# Camera list with one line of data per camera:",
        "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]",
        f"# Number of cameras: {len(model.cameras)}",
    ]
    cams += [
        f"{c.camera_id} {c.model.value} {c.width} {c.height} {_fmt(c.params)}"
        for c in model.cameras
    ]
    atomic_write_text(folder / "cameras.txt", "\n".join(cams) + "\n")

    mean_obs = (
        np.mean([np.count_nonzero(i.point3d_ids >= 0) for i in model.images]) if model.images else 0
    )
    imgs = [
        "# Image list with two lines of data per image:",
        "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME",
        "#   POINTS2D[] as (X, Y, POINT3D_ID)",
        f"# Number of images: {len(model.images)}, mean observations per image: {mean_obs}",
    ]
    for im in model.images:
        imgs.append(f"{im.image_id} {_fmt(im.qvec)} {_fmt(im.tvec)} {im.camera_id} {im.name}")
        imgs.append(
            " ".join(
                f"{x!r} {y!r} {pid}"
                for (x, y), pid in zip(im.xys.astype(float).tolist(), im.point3d_ids.tolist())
            )
        )
    atomic_write_text(folder / "images.txt", "\n".join(imgs) + "\n")

    pts = model.points
    track_lengths = [len(t) for t in pts.tracks]
    header = [
        "# 3D point list with one line of data per point:",
        "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)",
        f"# Number of points: {len(pts.ids)}, mean track length: "
        f"{np.mean(track_lengths) if track_lengths else 0}",
    ]
    body = []
    for pid, xyz, rgb, err, track in zip(
        pts.ids.tolist(), pts.xyz, pts.rgb.tolist(), pts.error.tolist(), pts.tracks
    ):
        fields = [str(pid), _fmt(xyz), " ".join(map(str, rgb)), repr(float(err))]
        if len(track):
            fields.append(" ".join(map(str, np.asarray(track).reshape(-1).tolist())))
        body.append(" ".join(fields))
    atomic_write_text(folder / "points3D.txt", "\n".join(header + body) + "\n")
