"""The scene folder contract (see ARCHITECTURE.md) loaded into one `Scene` record.

    scene/
      images/             photos (jpg/png), any size; EXIF orientation honoured
      sparse/0/           optional COLMAP model (.bin or .txt)
      transforms.json     optional alternative (OpenGL axes), used when sparse/0 is absent
      split.json          optional {"train": [...], "test": [...]}
      gt/mesh.ply         optional ground-truth mesh, same world frame
      gt/depth/<stem>.npy optional ground-truth z-depth, float32 metres, 0 = unknown
      scene.json          optional metadata, e.g. {"scale": "metres", "up": [0, 0, 1]}

Cameras describe the images as `Scene.read_image` returns them (EXIF orientation applied);
a size mismatch is an error, not something to rescale silently.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from g4splat_shared.camera import Camera
from g4splat_shared.scene_io.colmap import SparsePoints, is_colmap_model, read_colmap_model
from g4splat_shared.scene_io.images import is_image_file, oriented_size, read_rgb
from g4splat_shared.scene_io.split import Split, read_split
from g4splat_shared.scene_io.transforms_json import read_transforms_json

SPARSE_MODEL_DIR = Path("sparse") / "0"
TRANSFORMS_FILE = "transforms.json"
METADATA_FILE = "scene.json"
GT_MESH = Path("gt") / "mesh.ply"
GT_DEPTH_DIR = Path("gt") / "depth"


@dataclass(frozen=True)
class Scene:
    """A loaded scene folder.

    Attributes:
        root: the scene folder.
        image_names: file names in images/, sorted.
        cameras: image name -> camera for every posed image present in images/; None for an
            unposed scene. Images the pose source does not cover are absent from the dict.
        points: sparse points of the COLMAP model; None without one.
        split: the split file's content, names checked against `image_names`; None without one.
        gt_mesh_path, gt_depth_dir: ground truth when present.
        metadata: scene.json's object, {} when absent.
    """

    root: Path
    image_names: list[str]
    cameras: dict[str, Camera] | None
    points: SparsePoints | None
    split: Split | None
    gt_mesh_path: Path | None
    gt_depth_dir: Path | None
    metadata: dict[str, Any]

    def _check_name(self, name: str) -> None:
        if name not in self.image_names:
            raise KeyError(f"scene {self.root} has no image {name!r}")

    def image_path(self, name: str) -> Path:
        self._check_name(name)
        return self.root / "images" / name

    def read_image(self, name: str) -> np.ndarray:
        """[H, W, 3] uint8 RGB, EXIF orientation applied."""
        return read_rgb(self.image_path(name))

    def read_gt_depth(self, name: str) -> np.ndarray | None:
        """[H, W] float32 ground-truth z-depth in metres (0 = unknown), None when absent."""
        self._check_name(name)
        if self.gt_depth_dir is None:
            return None
        path = self.gt_depth_dir / f"{Path(name).stem}.npy"
        if not path.exists():
            return None
        depth = np.load(path).astype(np.float32)
        if depth.ndim != 2:
            raise ValueError(f"{path}: ground-truth depth must be [H, W], got {depth.shape}")
        depth[~np.isfinite(depth) | (depth < 0)] = 0.0
        return depth

    def train_names(self) -> list[str]:
        """The split's training images, or every image without a split."""
        return list(self.split.train) if self.split is not None else list(self.image_names)

    def test_names(self) -> list[str]:
        """The split's held-out images, or none without a split."""
        return list(self.split.test) if self.split is not None else []


def _read_poses(root: Path, image_names: list[str]) -> tuple[dict[str, Camera] | None,
                                                             SparsePoints | None]:
    sparse = root / SPARSE_MODEL_DIR
    present = set(image_names)
    if is_colmap_model(sparse):
        model = read_colmap_model(sparse)
        cameras, points, source = model.cameras, model.points, sparse
    elif (root / TRANSFORMS_FILE).exists():
        # Matched by file name: the contract puts every image in images/, whatever path the
        # file gives.
        frames = read_transforms_json(root / TRANSFORMS_FILE, skip_missing_images=False)
        cameras, points, source = [f.camera for f in frames], None, root / TRANSFORMS_FILE
    else:
        return None, None
    by_name = {c.name: c for c in cameras if c.name in present}
    if not by_name:
        example = f" (e.g. {cameras[0].name!r})" if cameras else ""
        raise ValueError(
            f"{source}: none of its {len(cameras)} image names{example} is in {root / 'images'}"
        )
    return by_name, points


def _check_sizes(root: Path, cameras: dict[str, Camera]) -> None:
    for name, cam in cameras.items():
        size = oriented_size(root / "images" / name)
        if size != (cam.width, cam.height):
            raise ValueError(
                f"image {name!r} is {size[0]}x{size[1]} (EXIF orientation applied) but its "
                f"camera is {cam.width}x{cam.height}; cameras must describe the images as stored"
            )


def _read_metadata(path: Path) -> dict[str, Any]:
    if not path.exists():
        return {}
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not valid JSON ({err})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object")
    return data


def load_scene(root: Path, split_file: str = "split.json") -> Scene:
    """Load a scene folder.

    Poses come from sparse/0 (binary or text COLMAP), else transforms.json, else none.

    Args:
        root: the scene folder.
        split_file: split file name inside `root`.
    Raises:
        ValueError: with a one-line reason, for a missing folder, a missing or empty images/,
            a pose source naming none of the images, a camera whose size differs from its
            image, or a split naming images that are not in images/.
    """
    root = Path(root)
    if not root.is_dir():
        raise ValueError(f"scene folder {root} does not exist")
    images = root / "images"
    if not images.is_dir():
        raise ValueError(f"scene {root} has no images/ folder")
    image_names = sorted(p.name for p in images.iterdir() if is_image_file(p))
    if not image_names:
        raise ValueError(f"{images} holds no .jpg or .png images")
    cameras, points = _read_poses(root, image_names)
    if cameras is not None:
        _check_sizes(root, cameras)
    split = None
    split_path = root / split_file
    if split_path.exists():
        split = read_split(split_path)
        unknown = sorted(set(split.train + split.test) - set(image_names))
        if unknown:
            raise ValueError(f"{split_path} names images not in {images}: {unknown[:5]}")
    return Scene(
        root=root,
        image_names=image_names,
        cameras=cameras,
        points=points,
        split=split,
        gt_mesh_path=root / GT_MESH if (root / GT_MESH).is_file() else None,
        gt_depth_dir=root / GT_DEPTH_DIR if (root / GT_DEPTH_DIR).is_dir() else None,
        metadata=_read_metadata(root / METADATA_FILE),
    )
