"""Scene input and output: COLMAP models, transforms.json, splits, undistortion, 7-Scenes
RGB-D frames, and the scene folder loader. Light: OpenCV loads only inside `undistort_image`."""

from g4splat_shared.scene_io.colmap import (
    ColmapModel,
    SparsePoints,
    read_colmap_model,
    write_colmap_binary,
    write_colmap_text,
)
from g4splat_shared.scene_io.images import IMAGE_SUFFIXES, oriented_size, read_rgb
from g4splat_shared.scene_io.kapture import RgbdFrame, read_depth_png_mm, read_seven_scenes
from g4splat_shared.scene_io.scene import Scene, load_scene
from g4splat_shared.scene_io.split import Split, read_split, write_split
from g4splat_shared.scene_io.transforms_json import (
    TransformsFrame,
    read_transforms_json,
    write_transforms_json,
)
from g4splat_shared.scene_io.undistort import (
    distort_points,
    undistort_image,
    undistort_points,
    undistorted_camera,
)

__all__ = [
    "IMAGE_SUFFIXES",
    "ColmapModel",
    "RgbdFrame",
    "Scene",
    "SparsePoints",
    "Split",
    "TransformsFrame",
    "distort_points",
    "load_scene",
    "oriented_size",
    "read_colmap_model",
    "read_depth_png_mm",
    "read_rgb",
    "read_seven_scenes",
    "read_split",
    "read_transforms_json",
    "undistort_image",
    "undistort_points",
    "undistorted_camera",
    "write_colmap_binary",
    "write_colmap_text",
    "write_split",
    "write_transforms_json",
]
