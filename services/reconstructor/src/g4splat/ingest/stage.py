"""Stage `ingest`: publish the input as a scene folder at `work/ingest/scene/`.

Inputs: a scene folder (images/ with optional sparse/0 or transforms.json, split files,
scene.json, gt/), a plain folder of photos, a zip of either, or a video file (or a folder or
zip holding just one video). Zips unpack into `work/ingest/unpacked/`.
"""

from __future__ import annotations

from typing import Any

from g4splat.ingest.publish import fresh_dir, publish_dir, remove_path
from g4splat.ingest.scene_builder import build_from_photos, build_from_scene, build_from_video
from g4splat.ingest.sources import InputKind, resolve_input
from g4splat.job.context import JobContext
from g4splat.job.layout import INGESTED_SCENE_DIR


class IngestStage:
    name = "ingest"

    def run(self, ctx: JobContext) -> dict[str, Any]:
        config = ctx.config.ingest
        work = ctx.stage_dir(self.name)
        unpacked = work / "unpacked"
        remove_path(unpacked)
        source = resolve_input(ctx.scene_dir, unpacked, config.max_unpacked_bytes)
        if source.ignored:
            ctx.note(f"ingest ignored {len(source.ignored)} files that are not photos (e.g. {source.ignored[0]})")
        build = fresh_dir(work / ".scene.partial")
        if source.kind is InputKind.VIDEO:
            result = build_from_video(source.path, build, config, ctx.report, from_zip=source.from_zip)
        elif source.kind is InputKind.IMAGE_FOLDER:
            result = build_from_photos(source.photos, build, config, ctx.report, from_zip=source.from_zip)
        else:
            result = build_from_scene(source.path, build, config, ctx.report, ctx.note, from_zip=source.from_zip)
        publish_dir(build, ctx.out_dir / INGESTED_SCENE_DIR)
        remove_path(unpacked)
        return result.summary()
