"""`cameras/`: the views of a job as a COLMAP text model and a transforms.json.

`cameras/cameras.txt, images.txt, points3D.txt` hold the pinhole training cameras (and the
initial sparse points); `cameras/transforms.json` the same cameras in the nerfstudio / instant-ngp
convention, each frame's `file_path` being `images/<name>` as in the scene folder.

Views made by the generative loop follow the training views in both, named
`generated/<name>`; their images are copied to `cameras/generated/<name>`, so that those
frames' paths resolve beside the json.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from g4splat_shared.camera import Camera
from g4splat_shared.scene_io import SparsePoints, write_colmap_text, write_transforms_json

COLMAP_FILES = ("cameras.txt", "images.txt", "points3D.txt")
GENERATED_DIR = "generated"


@dataclass(frozen=True)
class GeneratedFrame:
    """A generated view: its camera (`camera.name` its image name) and the image file."""

    camera: Camera
    image_path: Path


def write_cameras(
    folder: str | os.PathLike[str],
    cameras: Sequence[Camera],
    points: SparsePoints | None = None,
    generated: Sequence[GeneratedFrame] = (),
) -> Path:
    """Write the COLMAP text model and transforms.json of `cameras` and `generated` into `folder`.

    The COLMAP files are written into a temporary folder beside `folder` and each moved into
    place, so that no reader sees a half-written file.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    extra = [replace(g.camera, name=f"{GENERATED_DIR}/{g.camera.name}") for g in generated]
    with tempfile.TemporaryDirectory(prefix=".cameras.", dir=folder) as tmp:
        write_colmap_text(Path(tmp), [*cameras, *extra], points)
        for name in COLMAP_FILES:
            os.replace(Path(tmp) / name, folder / name)
    for frame in generated:
        target = folder / GENERATED_DIR / frame.camera.name
        target.parent.mkdir(parents=True, exist_ok=True)
        partial = target.with_name(f".{target.name}.partial")
        shutil.copyfile(frame.image_path, partial)
        os.replace(partial, target)
    training = [replace(c, name=f"images/{c.name}") for c in cameras]
    write_transforms_json(folder / "transforms.json", [*training, *extra], image_dir="")
    return folder
