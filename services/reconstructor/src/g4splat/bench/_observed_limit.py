"""The observed-limit row of the ablation: what the training views' true depth alone gives.

The ground-truth depth of the training views, fused into a mesh exactly as the `mesh` stage
fuses rendered depth (same resolution, TSDF settings and cleaning) and evaluated like any
method. No method that invents nothing can see more of the room than this, so each row's
recall is read against it: on a wide split, its completeness is the share of the room the
five photos show at all.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

ROW_LABEL = "observed limit (GT depth of the training views)"


def observed_limit_run(scene_dir: Path, out: Path, config: Any, seed: int) -> dict[str, Any]:
    """Fuse the training views' ground-truth depth into `out/mesh.ply` and evaluate it.

    Args:
        scene_dir: a scene with gt/depth and gt/mesh.ply; its split.json names the views.
        out: the row's output folder (created); gets mesh.ply/.glb/.obj and metrics.json.
        config: the job config (its `train.downscale`, `mesh` and `eval` sections).
        seed: seed of the evaluation samples.
    Returns:
        metrics.json's document.
    Raises:
        UserError: the scene lacks ground-truth depth for a training view.
    """
    import torch
    from g4splat_shared.atomic import atomic_write_json
    from g4splat_shared.scene_io import load_scene

    from g4splat.core.errors import UserError
    from g4splat.depth_init.resample import nearest_resample
    from g4splat.eval.evaluate import evaluate_output
    from g4splat.mesh.extract import extract_mesh
    from g4splat.mesh.mesh_files import write_mesh_files
    from g4splat.mesh.tsdf import DepthView
    from g4splat.poses.views import downscaled

    scene = load_scene(scene_dir)
    views = []
    for name in scene.train_names():
        depth = scene.read_gt_depth(name)
        if depth is None or scene.cameras is None:
            raise UserError(f"scene {scene_dir} has no ground-truth depth for {name}", code="no_ground_truth")
        camera = downscaled(scene.cameras[name], config.train.downscale)
        small = nearest_resample(np.asarray(depth, dtype=np.float32), camera.width, camera.height)
        image = torch.from_numpy(scene.read_image(name).astype(np.float32) / 255.0).permute(2, 0, 1)[None]
        rgb = torch.nn.functional.interpolate(image, size=(camera.height, camera.width), mode="area")[0]
        views.append(DepthView(camera=camera, depth=small, rgb=rgb.permute(1, 2, 0).numpy()))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_mesh_files(out, extract_mesh(views, config.mesh).mesh)
    doc = evaluate_output(out, scene, config.eval, seed=seed).to_json()
    atomic_write_json(out / "metrics.json", doc)
    return doc
