"""Runs a list of stages for a job: resume from checkpoints, timing, progress, the manifest."""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from g4splat_shared.atomic import atomic_write_json
from g4splat_shared.enums import StageStatus

from g4splat.core.cpu_threads import current_threads
from g4splat.job.context import JobCanceled, JobContext
from g4splat.job.layout import MANIFEST_FILE, done_marker
from g4splat.job.manifest import Manifest, library_versions, utc_now
from g4splat.job.stage import Stage


def stage_is_done(out_dir: Path, stage_name: str) -> bool:
    return done_marker(out_dir, stage_name).exists()


def _load_or_create_manifest(ctx: JobContext) -> Manifest:
    path = ctx.out_dir / MANIFEST_FILE
    if path.exists():
        manifest = Manifest.load(ctx.out_dir)
        if manifest.seed != ctx.seed or manifest.method != ctx.method:
            raise ValueError(
                f"{ctx.out_dir} holds a run with method={manifest.method.value} seed={manifest.seed}; "
                "use another --out folder or remove it"
            )
        return manifest
    return Manifest(
        input=str(ctx.scene_dir),
        method=ctx.method,
        preset=ctx.preset,
        seed=ctx.seed,
        config=ctx.config.model_dump(mode="json"),
    )


def run_stages(ctx: JobContext, stages: Sequence[Stage]) -> Manifest:
    """Run `stages` in order, skipping those whose done marker exists.

    Returns the final manifest. Raises the stage's exception (after recording it) on failure,
    and `JobCanceled` when the job is canceled.
    """
    ctx.out_dir.mkdir(parents=True, exist_ok=True)
    manifest = _load_or_create_manifest(ctx)
    manifest.versions = library_versions()
    for record_name in (s.name for s in stages):
        manifest.stage(record_name)
    manifest.save(ctx.out_dir)

    for index, stage in enumerate(stages):
        record = manifest.stage(stage.name)
        ctx.current_stage = stage.name
        ctx.progress.stage_started(stage.name, index, len(stages))
        marker = done_marker(ctx.out_dir, stage.name)
        if marker.exists():
            done = json.loads(marker.read_text())
            record.status = StageStatus.DONE
            record.seconds = done.get("seconds")
            record.summary = done.get("summary", {})
            ctx.progress.stage_finished(stage.name, 0.0, skipped=True)
            continue
        ctx.check()
        record.status = StageStatus.RUNNING
        record.started_at = utc_now()
        record.threads = current_threads()
        record.error = None
        manifest.save(ctx.out_dir)
        start = time.perf_counter()
        try:
            summary: dict[str, Any] = stage.run(ctx) or {}
        except JobCanceled:
            record.status = StageStatus.PENDING
            manifest.notes = list(dict.fromkeys(manifest.notes + ctx.notes))
            manifest.save(ctx.out_dir)
            raise
        except Exception as exc:
            record.status = StageStatus.FAILED
            record.seconds = time.perf_counter() - start
            record.error = f"{type(exc).__name__}: {exc}"
            manifest.notes = list(dict.fromkeys(manifest.notes + ctx.notes))
            manifest.save(ctx.out_dir)
            raise
        seconds = time.perf_counter() - start
        atomic_write_json(marker, {"seconds": seconds, "summary": summary})
        record.status = StageStatus.DONE
        record.seconds = seconds
        record.summary = summary
        manifest.notes = list(dict.fromkeys(manifest.notes + ctx.notes))
        manifest.save(ctx.out_dir)
        ctx.progress.stage_finished(stage.name, seconds, skipped=False)
    return manifest
