"""Generated views join the global planes: plane masks, incremental merge, plane-aware depth.

G4Splat Sec. 3.2: an inpainted view gets plane masks like an input view, its local planes are
merged into the global planes (an existing wall keeps its id and gains a member, a surface no
view showed before gets a new id), the planes are refitted on every view, and the view's
plane-aware depth becomes its structure supervision. The training views' published maps,
`planes.json` and the overlays are refreshed with the refitted planes.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
from g4splat_shared.camera import Camera

from g4splat.job.layout import PLANES_DIR
from g4splat.job.layout import PLANES_INDEX_FILE as INDEX_FILE
from g4splat.planes.config import PlanesConfig
from g4splat.planes.files import ViewPlaneDepth, membership_path, save_index
from g4splat.planes.global_planes import SavedMembership
from g4splat.planes.plane_masks import NO_PLANE, PlaneMasks, mean_normals
from g4splat.planes.scene_planes import PlaneView, detect_planes, fit_scene_planes

GENERATED_VISIBLE_VIEWS = 2
"""`visible_views` of a generated view's pixels with depth. Its seen depth is rendered from
surfels fitted to several photos and its inpainted depth is aligned to that render, so both
count as multi-view: the plane fit uses pixels seen by at least `planes.fit.min_views` (2),
and the plane-aware depth keeps the completed depth off the planes (a generated view has no
separate initial depth to fall back on)."""


def generated_plane_view(
    name: str, camera: Camera, image: np.ndarray, depth: np.ndarray, normals: np.ndarray
) -> PlaneView:
    """A generated view as the planes see it.

    Args:
        name: its stable name (e.g. `loop1_003`), the key of its plane memberships.
        camera: its camera; image: [H, W, 3] uint8 (inpainted); depth: [H, W] completed
            z-depth (`completed_depth`, NaN where unknown); normals: [H, W, 3] camera-frame
            normals (`depth_normals`).
    Returns:
        PlaneView with visible_views = GENERATED_VISIBLE_VIEWS where the depth is valid (0
        elsewhere), no initial depth, every pixel observed.
    """
    valid = np.isfinite(depth) & (depth > 0)
    return PlaneView(
        name=name,
        camera=camera,
        image=np.asarray(image, dtype=np.uint8),
        depth=np.asarray(depth, dtype=np.float32),
        normals=np.asarray(normals, dtype=np.float32),
        visible_views=np.where(valid, GENERATED_VISIBLE_VIEWS, 0),
    )


def masks_from_labels(labels: np.ndarray, normals: np.ndarray) -> PlaneMasks:
    """The PlaneMasks a saved label map [H, W] stands for (mean normals of `normals` [H, W, 3])."""
    labels = np.asarray(labels, dtype=np.int16)
    count = int(labels.max()) + 1 if (labels >= 0).any() else 0
    areas = np.bincount(labels[labels >= 0].astype(np.int64), minlength=count)
    return PlaneMasks(labels=labels, normals=mean_normals(labels, normals, count), areas=areas)


def global_labels(labels: np.ndarray, ids: Mapping[int, int]) -> np.ndarray:
    """[H, W] int32 global plane id per pixel of a local label map, NO_PLANE where none."""
    labels = np.asarray(labels)
    lut = np.full(max(int(labels.max()) + 1, 1), NO_PLANE, dtype=np.int32)
    for local_id, global_id in ids.items():
        if local_id < len(lut):
            lut[local_id] = global_id
    return np.where(labels >= 0, lut[np.clip(labels, 0, None)], NO_PLANE).astype(np.int32)


def saved_global_labels(out_dir: Path, name: str) -> np.ndarray:
    """[H, W] global plane ids of a published view (`work/planes/`), NO_PLANE where none."""
    membership = SavedMembership.load(membership_path(out_dir))
    ids = {ref.local_id: gid for gid, refs in membership.members.items() for ref in refs if ref.view == name}
    labels = np.load(Path(out_dir) / PLANES_DIR / f"{Path(name).stem}.labels.npy")
    return global_labels(labels, ids)


def depth_curvature(depth: np.ndarray, normals: np.ndarray, camera: Camera) -> np.ndarray:
    """[H, W] float32 mean curvature (k1 + k2) / 2 in 1 / scene units, as the charts give it;
    0 where undefined."""
    import torch

    from g4splat.geometry.depth import mean_curvature, unproject_depth

    d = torch.from_numpy(np.asarray(depth, dtype=np.float64))
    n = torch.from_numpy(np.nan_to_num(np.asarray(normals, dtype=np.float64)))
    valid = torch.isfinite(d) & (d > 0) & torch.from_numpy(np.isfinite(normals).all(-1))
    points = unproject_depth(torch.where(valid, d, torch.ones_like(d)), torch.from_numpy(camera.K))
    k, ok = mean_curvature(n, points, valid)
    return torch.where(ok, k / 2.0, torch.zeros_like(k)).numpy().astype(np.float32)


def _published_index(out_dir: Path) -> dict:
    path = Path(out_dir) / PLANES_DIR / INDEX_FILE
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing: the planes stage has not run")
    return json.loads(path.read_text())


def _saved_masks(out_dir: Path, view: PlaneView, published: set[str]) -> PlaneMasks | None:
    """The view's masks as last published, None when it has none of its size."""
    path = Path(out_dir) / PLANES_DIR / f"{Path(view.name).stem}.labels.npy"
    if view.name not in published or not path.exists():
        return None
    labels = np.load(path)
    if labels.shape != view.depth.shape:
        return None
    return masks_from_labels(labels, view.normals)


def planes_with_generated(
    out_dir: Path,
    generated: Sequence[PlaneView],
    planes_config: PlanesConfig,
    *,
    device: str = "cpu",
    seed: int,
    progress: Callable[[float, str], None] | None = None,
) -> dict[str, ViewPlaneDepth]:
    """Merge generated views into the global planes and publish everyone's plane-aware depth.

    The training views are loaded as the planes stage loads them (`load_plane_views`); views
    already published in `work/planes/` (the training views, and generated views of an earlier
    call) keep their saved masks, so the saved membership still names their planes; the others
    get new masks (`detect_planes`). The local planes are merged starting from the saved
    membership (ids persist; new views join existing planes or start new ones), every plane is
    refitted, and `work/planes/` (maps, merge state, overlays, points, index listing the
    generated views with `"generated": true`) and `OUT/planes.json` are rewritten.

    Args:
        out_dir: the job folder, after the planes stage.
        generated: every generated view so far, earlier loops' included (a plane is rebuilt
            from the members passed in, so views left out would leave it), at any resolution.
        planes_config: the planes stage's section; device: where SAM runs (when configured).
        seed: seeds the masks' k-means and the fits.
        progress: called with (fraction, message).
    Returns:
        the generated views' published maps by name (curvature: 0 on planes, the completed
        depth's mean curvature elsewhere).
    Raises:
        FileNotFoundError: the planes stage has not run in `out_dir`.
        ValueError: a generated view's name is a training view's.
    """
    from g4splat.planes.publish import load_plane_views, publish_plane_depth, write_exports
    from g4splat.planes.segmentation import make_segmenter

    report = progress or (lambda fraction, message: None)
    index = _published_index(out_dir)
    previous = SavedMembership.load(membership_path(out_dir))
    training, curvature = load_plane_views(out_dir, planes_config.resolution)
    clash = {v.name for v in training} & {v.name for v in generated}
    if clash:
        raise ValueError(f"generated views must not reuse training view names: {sorted(clash)}")
    views = list(training) + list(generated)
    published = {entry["name"] for entry in index["views"]}
    segmenter = None
    masks: dict[str, PlaneMasks] = {}
    for i, view in enumerate(views):
        saved = _saved_masks(out_dir, view, published)
        if saved is None:
            report(0.3 * i / len(views), f"plane masks of {view.name}")
            segmenter = segmenter or make_segmenter(planes_config, device)
            saved = detect_planes(view, segmenter, planes_config, seed=seed)
        masks[view.name] = saved
    planes = fit_scene_planes(
        views,
        masks,
        planes_config,
        unit_scale=float(index["unit_scale"]),
        seed=seed,
        previous=previous,
        progress=lambda fraction, message: report(0.3 + 0.5 * fraction, message),
    )
    report(0.8, "plane-aware depth")
    for view in generated:
        curvature[view.name] = depth_curvature(view.depth, view.normals, view.camera)
    depths, maps, entries = publish_plane_depth(out_dir, views, masks, planes, planes_config, curvature)
    planes.membership.save(membership_path(out_dir))
    report(0.9, "exports")
    write_exports(out_dir, views, masks, depths, planes)
    generated_names = {v.name for v in generated}
    for entry in entries:
        if entry["name"] in generated_names:
            entry["generated"] = True
    save_index(out_dir, float(index["unit_scale"]), entries)
    return {v.name: maps[v.name] for v in generated}
