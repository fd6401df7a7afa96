"""`train_resumably`: `train_surfels` with a snapshot file, for the stages that train (the train
stage and each generative loop). A job whose worker died goes on from the last snapshot of the
same run; the file is removed once training ends."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Sequence
from pathlib import Path

from g4splat.job.context import JobContext
from g4splat.render.surfel_model import SurfelModel
from g4splat.render.views import TrainView
from g4splat.train.config import TrainConfig
from g4splat.train.snapshot import load_snapshot, save_snapshot
from g4splat.train.trainer import TrainResult, train_surfels


def run_fingerprint(ctx: JobContext, config: TrainConfig, seed: int, model: SurfelModel, views: int) -> str:
    """What makes two trainings the same run: the settings that shape it, the seed and inputs."""
    what = {
        "train": config.model_dump(mode="json", exclude={"snapshot_interval_s"}),
        "raster": ctx.config.raster.model_dump(mode="json"),
        "seed": seed,
        "initial_surfels": model.num_surfels,
        "views": views,
    }
    return hashlib.sha256(json.dumps(what, sort_keys=True).encode()).hexdigest()


def train_resumably(
    ctx: JobContext,
    model: SurfelModel,
    views: Sequence[TrainView],
    config: TrainConfig,
    *,
    seed: int,
    snapshot_path: Path,
    progress: Callable[[float, str], None],
) -> TrainResult:
    """Train `model` (fresh: the run's initial surfels) on `views`, resuming from
    `snapshot_path` when it holds a snapshot of this run; snapshots are written there while
    training and removed after."""
    fingerprint = run_fingerprint(ctx, config, seed, model, len(views))
    resume = load_snapshot(snapshot_path, fingerprint)
    if resume is not None:
        model = SurfelModel.from_state(resume.model).to(model.means.device)
        ctx.note(f"{snapshot_path.parent.name}: training resumed from its snapshot at iteration {resume.iteration}")
    result = train_surfels(
        model,
        views,
        config,
        seed=seed,
        raster=ctx.config.raster,
        progress=progress,
        should_stop=ctx.is_canceled,
        resume=resume,
        on_snapshot=lambda snapshot: save_snapshot(snapshot, snapshot_path),
        fingerprint=fingerprint,
    )
    if not result.stopped:
        snapshot_path.unlink(missing_ok=True)
    return result
