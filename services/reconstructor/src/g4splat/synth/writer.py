"""Writes a generated scene as a scene folder (the contract in ARCHITECTURE.md).

    SCENE/images/0000.png ...            RGB, 8-bit
    SCENE/sparse/0/*.txt                 COLMAP text model of all views; points3D.txt empty
                                         on purpose (ground-truth points would leak into
                                         the benchmark: the pipeline triangulates its own)
    SCENE/split.json split-N.json        nested training sets, one shared test set
    SCENE/split-wide.json                the default size's widest views of the largest set
                                         (least mutual overlap; `g4splat.synth.wide_split`)
    SCENE/gt/mesh.ply                    the exact scene mesh, vertex colours = albedo
    SCENE/gt/depth/<stem>.npy            float32 z-depth (metres), 0 = no hit
    SCENE/gt/normals/<stem>.npy          float16 world normals facing the camera [H, W, 3]
    SCENE/scene.json                     kind, seed, scale, up, generator, bounds, objects

scene.json is written last, so a folder that has it is complete.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import open3d as o3d
from g4splat_shared.atomic import atomic_write_json, atomic_write_with
from g4splat_shared.scene_io import Split, write_colmap_text, write_split
from PIL import Image

from g4splat.synth.generator import SynthScene
from g4splat.synth.textures import albedo, linear_to_srgb8
from g4splat.synth.wide_split import write_wide_split

GENERATOR = "g4splat scene synth"
_MESH_COLOUR_FOOTPRINT_M = 0.05


@dataclass(frozen=True)
class WrittenScene:
    """What `write_scene` produced.

    Attributes:
        root: the scene folder; views: images written; pieces: furniture pieces;
        triangles: scene mesh size; min_depth_m: nearest surface over all views (metres);
        seconds: wall time of rendering and writing.
    """

    root: Path
    views: int
    pieces: int
    triangles: int
    min_depth_m: float
    seconds: float


def require_empty_folder(path: Path) -> None:
    """Raise FileExistsError when `path` exists and is not an empty folder."""
    path = Path(path)
    if path.exists() and (not path.is_dir() or any(path.iterdir())):
        raise FileExistsError(f"{path} exists and is not empty; choose a new --out folder")


def _save_png(path: Path, rgb: np.ndarray) -> None:
    atomic_write_with(
        path, lambda tmp: Image.fromarray(rgb).save(tmp, format="PNG", compress_level=3)
    )


def _save_npy(path: Path, array: np.ndarray) -> None:
    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            np.save(fh, array)

    atomic_write_with(path, write)


def vertex_colours(scene: SynthScene) -> np.ndarray:
    """[V, 3] uint8 sRGB albedo of each mesh vertex, blurred over a few centimetres.

    Every vertex belongs to exactly one primitive, so its texture coordinate is that of any
    triangle corner it is.
    """
    mesh = scene.layout.mesh
    corners = mesh.triangles.reshape(-1)
    _, first = np.unique(corners, return_index=True)
    triangle = first // 3
    uv = mesh.corner_uv.reshape(-1, 2)[first]
    table = scene.raycaster.table
    footprint = np.full(len(first), _MESH_COLOUR_FOOTPRINT_M)
    colours = np.zeros((len(mesh.vertices), 3), dtype=np.uint8)
    colours[np.unique(corners)] = linear_to_srgb8(
        albedo(table, mesh.material[triangle], uv, footprint)
    )
    return colours


def _write_mesh(path: Path, scene: SynthScene) -> None:
    mesh = scene.layout.mesh
    legacy = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(mesh.vertices),
        o3d.utility.Vector3iVector(mesh.triangles.astype(np.int32)),
    )
    legacy.vertex_colors = o3d.utility.Vector3dVector(vertex_colours(scene) / 255.0)
    legacy.compute_vertex_normals()

    def write(tmp: str) -> None:
        if not o3d.io.write_triangle_mesh(tmp, legacy, write_ascii=False):
            raise OSError(f"Open3D could not write {path}")

    atomic_write_with(path, write)


def scene_metadata(scene: SynthScene) -> dict:
    bounds = scene.layout.bounds()
    return {
        "kind": scene.kind.value,
        "seed": scene.seed,
        "scale": "metres",
        "up": [0, 0, 1],
        "generator": GENERATOR,
        "bounds": [[round(float(x), 6) for x in row] for row in bounds],
        "views": len(scene.cameras),
        "train_view_counts": sorted(scene.splits.train),
        "objects": [p.name for p in scene.layout.pieces],
    }


def write_scene(
    root: Path,
    scene: SynthScene,
    on_view: Callable[[str], None] | None = None,
    workers: int = 2,
) -> WrittenScene:
    """Render every view of `scene` and write the scene folder at `root`.

    Args:
        root: an absent or empty folder.
        on_view: called with each view's name once it is written (in completion order).
        workers: views rendered at once (rendering releases the GIL).
    Raises:
        FileExistsError: `root` holds something already.
    """
    root = Path(root)
    require_empty_folder(root)
    start = time.perf_counter()
    for sub in ("images", "sparse/0", "gt/depth", "gt/normals"):
        (root / sub).mkdir(parents=True, exist_ok=True)

    def render_one(index: int) -> tuple[str, float]:
        camera = scene.cameras[index]
        view = scene.raycaster.render(camera)
        stem = Path(camera.name).stem
        _save_png(root / "images" / camera.name, view.rgb)
        _save_npy(root / "gt" / "depth" / f"{stem}.npy", view.depth)
        _save_npy(root / "gt" / "normals" / f"{stem}.npy", view.normals.astype(np.float16))
        hit = view.depth > 0
        return camera.name, float(view.depth[hit].min()) if np.any(hit) else 0.0

    nearest = np.inf
    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        for name, depth in pool.map(render_one, range(len(scene.cameras))):
            nearest = min(nearest, depth)
            if on_view is not None:
                on_view(name)

    write_colmap_text(root / "sparse" / "0", list(scene.cameras))
    test = scene.names(scene.splits.test)
    for count, train in scene.splits.train.items():
        write_split(root / f"split-{count}.json", Split(train=scene.names(train), test=test))
    default = scene.splits.train[scene.config.default_train_views]
    write_split(root / "split.json", Split(train=scene.names(default), test=test))
    write_wide_split(root, scene.config.default_train_views)
    _write_mesh(root / "gt" / "mesh.ply", scene)
    atomic_write_json(root / "scene.json", scene_metadata(scene))
    return WrittenScene(
        root=root,
        views=len(scene.cameras),
        pieces=len(scene.layout.pieces),
        triangles=scene.layout.mesh.triangle_count,
        min_depth_m=float(nearest),
        seconds=time.perf_counter() - start,
    )
