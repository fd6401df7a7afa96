"""`cameras/`: the views of a job as a COLMAP text model and a transforms.json.

`cameras/cameras.txt, images.txt, points3D.txt` hold the pinhole training cameras (and the
initial sparse points); `cameras/transforms.json` the same cameras in the nerfstudio / instant-ngp
convention, each frame's `file_path` being `images/<name>` as in the scene folder.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

from g4splat_shared.camera import Camera
from g4splat_shared.scene_io import SparsePoints, write_colmap_text, write_transforms_json

COLMAP_FILES = ("cameras.txt", "images.txt", "points3D.txt")


def write_cameras(
    folder: str | os.PathLike[str], cameras: Sequence[Camera], points: SparsePoints | None = None
) -> Path:
    """Write the COLMAP text model and transforms.json of `cameras` into `folder`.

    The COLMAP files are written into a temporary folder beside `folder` and each moved into
    place, so that no reader sees a half-written file.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=".cameras.", dir=folder) as tmp:
        write_colmap_text(Path(tmp), list(cameras), points)
        for name in COLMAP_FILES:
            os.replace(Path(tmp) / name, folder / name)
    write_transforms_json(folder / "transforms.json", list(cameras))
    return folder
