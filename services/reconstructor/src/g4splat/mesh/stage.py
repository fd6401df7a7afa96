"""Stage `mesh`: render depth and colour at the training views, fuse, clean, export, preview.

Writes `mesh.ply`, `mesh.glb`, `mesh.obj` and `renders/mesh_preview.png`.
"""

from __future__ import annotations

from typing import Any

from g4splat_shared.atomic import atomic_write_with
from PIL import Image

from g4splat.job.context import JobContext
from g4splat.job.layout import MESH_PREVIEW_FILE, current_surfels_path
from g4splat.mesh.clean import crop_below
from g4splat.mesh.extract import depth_view, extract_mesh
from g4splat.mesh.mesh_files import write_mesh_files
from g4splat.mesh.preview import preview_camera, render_mesh_preview
from g4splat.mesh.types import TriangleMesh
from g4splat.planes.room_file import RoomHeightsFile, load_room
from g4splat.poses.views import PosedViews, downscaled
from g4splat.render.surfels import render_surfels


class MeshStage:
    name = "mesh"

    def run(self, ctx: JobContext) -> dict[str, Any]:
        import torch

        from g4splat.render.backend_choice import resolve_raster
        from g4splat.render.checkpoint import load_checkpoint

        config = ctx.config.mesh
        train = ctx.config.train
        model, _ = load_checkpoint(current_surfels_path(ctx.out_dir))
        raster, notes = resolve_raster(ctx.config.raster)
        for text in notes:
            ctx.note(text)
        backend = raster.backend.value
        views = PosedViews.load(ctx.out_dir)
        cameras = [downscaled(v.camera, train.downscale) for v in views.train]
        depth_views = []
        for i, camera in enumerate(cameras):
            ctx.report(0.6 * i / len(cameras), f"rendering depth at {camera.name}")
            render = render_surfels(
                model,
                camera,
                backend=backend,
                raster=raster,
                background=train.background,
                device=ctx.config.device,
            )
            depth_views.append(depth_view(render, camera, config, train.background))
        ctx.report(0.6, f"surface extraction ({config.surface.value})")
        try:
            result = extract_mesh(depth_views, config, threads=torch.get_num_threads())
        except ValueError as exc:
            raise RuntimeError(f"mesh extraction failed: {exc} (no surfel renders opaque)") from exc
        if result.mesh.is_empty():
            raise RuntimeError(f"surface extraction ({config.surface.value}) produced an empty mesh")
        mesh, floor_crop = under_floor_cropped(result.mesh, load_room(ctx.out_dir), config.floor_crop_margin_m)
        if floor_crop is not None and floor_crop["removed_triangles"]:
            ctx.note(
                f"mesh: {floor_crop['removed_triangles']} triangles ({floor_crop['removed_area_pct']:.1f} % of the area) "
                f"more than {config.floor_crop_margin_m} m under the floor removed"
            )
        ctx.report(0.8, "writing mesh.ply, mesh.glb, mesh.obj")
        write_mesh_files(ctx.out_dir, mesh)
        ctx.report(0.9, "preview")
        view = preview_camera(views.train_cameras(), config.preview_width)
        picture = render_mesh_preview(mesh, view)
        atomic_write_with(ctx.out_dir / MESH_PREVIEW_FILE, lambda tmp: Image.fromarray(picture).save(tmp))
        summary = {**result.summary(), "vertices": mesh.num_vertices, "triangles": mesh.num_triangles}
        return {**summary, "floor_crop": floor_crop, "views": len(cameras), "backend": backend}


def under_floor_cropped(
    mesh: TriangleMesh, room: RoomHeightsFile | None, margin_m: float | None
) -> tuple[TriangleMesh, dict[str, Any] | None]:
    """`mesh` without what lies more than `margin_m` under a measured floor, and the record of the
    crop (None when there was none to make: no margin, no room file, or an assumed floor)."""
    if margin_m is None or room is None or not room.floor_measured:
        return mesh, None
    height = room.floor - margin_m * room.unit_scale
    cropped = crop_below(mesh, room.up, height)
    before, after = mesh.area(), cropped.area()
    return cropped, {
        "height": height,
        "floor": room.floor,
        "floor_from": room.floor_from,
        "removed_triangles": mesh.num_triangles - cropped.num_triangles,
        "removed_area_pct": 100.0 * (before - after) / before if before > 0 else 0.0,
    }
