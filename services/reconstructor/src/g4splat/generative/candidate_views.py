"""Phase 2b of a loop: each candidate camera rendered from the surfels, with what it sees.

A pixel is seen where the visibility grid says the training views observed its surface
(G4Splat's visibility masks), or, with alpha masks or without a grid, where the render is
opaque and has a depth.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from g4splat.generative.candidates import CandidateCameras
from g4splat.generative.config import MaskSource
from g4splat.generative.rendering import nan_where_empty, render_view
from g4splat.generative.view_selection import Candidate
from g4splat.generative.visibility_mask import alpha_mask, visibility_mask
from g4splat.job.context import JobContext
from g4splat.mesh.extract import depth_view
from g4splat.render.surfel_model import SurfelModel
from g4splat.render.surfels import SurfelRender


@dataclass(frozen=True)
class RenderedCandidate:
    """A candidate's render and what selection scores: its depth ([H, W], NaN = nothing hit)
    and seen mask ([H, W] bool), in `candidate`."""

    render: SurfelRender
    candidate: Candidate


def render_candidates(ctx: JobContext, model: SurfelModel, candidates: CandidateCameras) -> Iterator[RenderedCandidate]:
    """The candidate cameras rendered and masked one by one, in order, as they are asked for
    (selection stops asking once it has its views: the rest are never rendered); progress runs
    from 0.05 to 0.3."""
    g = ctx.config.generative
    cameras = candidates.cameras
    for i, (camera, _) in enumerate(cameras):
        ctx.report(0.05 + 0.25 * i / max(len(cameras), 1), f"rendering candidate {i + 1}/{len(cameras)}")
        render = render_view(ctx, model, camera)
        depth = nan_where_empty(depth_view(render, camera, ctx.config.mesh).depth)
        if g.mask_source is MaskSource.VISIBILITY and candidates.grid is not None:
            seen = visibility_mask(candidates.grid, camera, depth, render.alpha, g, device=ctx.config.device)
        else:
            seen = alpha_mask(render.alpha, g) & np.isfinite(depth)
        yield RenderedCandidate(render, Candidate(camera=camera, depth=depth, seen=seen))
