"""The one entry point of a reconstruction job, shared by `g4splat run` and the worker."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from g4splat_shared.enums import InpainterBackend, Method, Preset

from g4splat.config import resolve_config
from g4splat.config.pipeline import PipelineConfig
from g4splat.config.presets import merge_overrides
from g4splat.core.errors import UserError
from g4splat.job.context import DEFAULT_INPAINTER, JobContext, ProgressSink, SilentProgress
from g4splat.job.inpaint import Inpainter
from g4splat.job.manifest import Manifest
from g4splat.job.runner import run_stages
from g4splat.methods.registry import INPAINTING_METHODS, method_overrides, parse_method, stages_for


def default_device() -> str:
    """'cuda' when torch sees a GPU, else 'cpu'."""
    import torch

    return "cuda" if torch.cuda.is_available() else "cpu"


def job_config(
    preset: Preset,
    *,
    method: Method | None = None,
    views: int | None = None,
    overrides: dict[str, Any] | None = None,
    weights_dir: Path | None = None,
) -> PipelineConfig:
    """The resolved config of a job: paper defaults, preset, the method's changes
    (`methods.method_overrides`), then `overrides`.

    `device` becomes 'cuda' when a GPU is present unless `overrides` names it; `views` sets
    `poses.views`; `weights_dir` (the service settings', `Settings.configured_weights_dir`)
    becomes the weights folder of every section that loads weights and names none.
    """
    merged = merge_overrides(method_overrides(method) if method is not None else {}, overrides)
    merged.setdefault("device", default_device())
    if views is not None:
        merged.setdefault("poses", {})["views"] = views
    if weights_dir is not None:
        for section in _WEIGHTED_SECTIONS:
            merged.setdefault(section, {}).setdefault("weights_dir", str(weights_dir))
    try:
        return resolve_config(preset, merged)
    except ValueError as exc:
        raise UserError(f"invalid configuration: {_one_line(exc)}", code="bad_config") from exc


_WEIGHTED_SECTIONS = ("depth_init", "planes", "eval")
"""The config sections with a `weights_dir` (Depth Anything V2, SAM, LPIPS)."""


def run_reconstruction(
    input_path: Path,
    out_dir: Path,
    *,
    method: Method,
    preset: Preset,
    seed: int,
    views: int | None = None,
    inpainter: InpainterBackend | None = None,
    progress: ProgressSink | None = None,
    is_canceled: Callable[[], bool] | None = None,
    overrides: dict[str, Any] | None = None,
    inpaint_client: Inpainter | None = None,
    weights_dir: Path | None = None,
) -> Manifest:
    """Reconstruct the scene at `input_path` into `out_dir` (layout in ARCHITECTURE.md).

    Resumable: stages whose done marker exists in `out_dir`'s `work` / `done` folder are skipped, so calling
    it again with the same arguments after a crash or a cancel continues where it stopped.

    Args:
        input_path: a scene folder in the contract layout (posed or not), a folder of photos, a
            zip of either, or a video file; unposed input is posed by SfM.
        out_dir: the job folder; created if absent.
        method: the pipeline; only the methods of `g4splat.methods.registry` exist.
        preset: the compute budget.
        seed: seeds every random stage.
        views: number of training views (`split-N.json` when the scene has one, else N spread views).
        inpainter: the generative backend, for methods that inpaint (ignored, with a note,
            otherwise); default `DEFAULT_INPAINTER`.
        progress: receives stage starts, fractions and ends.
        is_canceled: polled inside long loops; when it returns True the job stops.
        overrides: nested {section: {field: value}} applied after the preset.
        inpaint_client: answers the inpaint requests of the methods that inpaint (the caller
            builds it: in this process for `g4splat run`, through the queues in the worker).
        weights_dir: the service settings' weights folder (see `job_config`).
    Returns:
        The final manifest (also saved as `out_dir/manifest.json`).
    Raises:
        UserError: bad input (missing or unsupported input, too few images, SfM failure, too few
            points, bad options).
        JobCanceled: `is_canceled()` turned true.
    """
    input_path = Path(input_path)
    if not input_path.exists():
        raise UserError(f"input not found: {input_path}", code="input_missing")
    if views is not None and views < 1:
        raise UserError(f"--views must be at least 1, got {views}", code="bad_views")
    method = parse_method(method)
    config = job_config(Preset(preset), method=method, views=views, overrides=overrides, weights_dir=weights_dir)
    stages = stages_for(method, loops=config.generative.loops)
    ctx = JobContext(
        scene_dir=input_path.resolve(),
        out_dir=Path(out_dir).resolve(),
        config=config,
        method=method,
        preset=Preset(preset),
        seed=seed,
        inpainter=InpainterBackend(inpainter) if inpainter is not None else DEFAULT_INPAINTER,
        inpaint_client=inpaint_client,
        progress=progress or SilentProgress(),
        is_canceled=is_canceled or (lambda: False),
    )
    if inpainter is not None and ctx.method not in INPAINTING_METHODS:
        backend = InpainterBackend(inpainter).value
        ctx.note(f"inpainter {backend} unused: method {ctx.method.value} does not inpaint")
    try:
        return run_stages(ctx, stages)
    except ValueError as exc:
        if not ctx.current_stage:
            raise UserError(_one_line(exc), code="out_dir_taken") from exc
        raise


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())
