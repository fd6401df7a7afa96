"""The mesh stage with each surface method, rerun on one trained test-preset job of the box room."""

from __future__ import annotations

import json

import numpy as np
import pytest
from g4splat_shared.enums import Method, Preset

from fixtures import box_room
from g4splat.eval.mesh_sampling import read_mesh
from g4splat.job.layout import done_marker
from g4splat.mesh.config import SurfaceMethod
from g4splat.methods.reconstruct import run_reconstruction

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    scene = box_room.write_scene(tmp_path_factory.mktemp("scene"), count=12, width=128, height=96, train=4)
    out = tmp_path_factory.mktemp("job")
    run_reconstruction(scene, out, method=Method.TWO_DGS, preset=Preset.TEST, seed=1)
    return scene, out


@pytest.mark.parametrize("surface", [SurfaceMethod.TSDF_NORMAL, SurfaceMethod.POISSON])
def test_rerunning_the_mesh_stage_with_another_surface_method(job, surface):
    scene, out = job
    for stage in ("mesh", "export", "eval"):
        done_marker(out, stage).unlink(missing_ok=True)
    manifest = run_reconstruction(
        scene, out, method=Method.TWO_DGS, preset=Preset.TEST, seed=1, overrides={"mesh": {"surface": surface.value}}
    )
    summary = manifest.stage("mesh").summary
    assert summary["surface"] == surface.value and summary["triangles"] > 0
    mesh = read_mesh(out / "mesh.ply")
    assert len(mesh.triangles) == summary["triangles"]
    # The surface lies in the room (test-preset surfels are rough: a margin of a tenth of it).
    room = read_mesh(scene / "gt" / "mesh.ply").vertices
    lo, hi = room.min(axis=0), room.max(axis=0)
    margin = 0.1 * (hi - lo).max()
    inside = np.all((mesh.vertices >= lo - margin) & (mesh.vertices <= hi + margin), axis=1)
    assert inside.mean() > 0.9
    # Vertex colours come from the renders, not Open3D's uncoloured grey.
    import open3d as o3d

    colors = np.asarray(o3d.io.read_triangle_mesh(str(out / "mesh.ply")).vertex_colors)
    assert len(colors) == len(mesh.vertices) and colors.std(axis=0).max() > 0.02
    metrics = json.loads((out / "metrics.json").read_text())
    assert np.isfinite(metrics["mesh"]["reference"]["chamfer_cm"])
