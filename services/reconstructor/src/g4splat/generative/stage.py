"""Stage `loop{k}`: one round of G4Splat's generative loop (Ni et al., Sec. 3.3).

Each phase has its module; this one runs them in order (after `planes_before`, which keeps
the published planes as the loop first found them, or puts them back when the loop runs again):

1. `reference_views`: the training views' depth (plane-aware when the planes stage ran, else
   the charts', else the surfels' rendered median depth) for the visibility grid.
2. `candidates`, `candidate_views`: candidate cameras (one per large global plane, then the
   elliptical path), each rendered from the current surfels and masked (visibility grid or
   alpha).
3. `inpaint_request`: `select_views` keeps a few; one inpaint request completes them. The
   request id and the completions are kept under `work/loop{k}/` before anything else
   happens, so a resumed job never asks twice.
4. `generated_views`, `refine_views`: the new views get depth (rendered where seen, an
   aligned estimate elsewhere); with planes, every loop's generated views so far join the
   global planes and get plane-aware depth; their colours are made consistent across views.
5. `loop_training`: the surfels train on the input views plus every generated view so far and
   are saved to `work/loop{k}/surfels.pt`.
6. `loop_outcome`: the loop record, the report and the stage's result.
"""

from __future__ import annotations

import time
from typing import Any

from g4splat.generative import files
from g4splat.generative.generated_views import earlier_generated_views, new_generated_views, save_generated_views
from g4splat.generative.inpaint_request import inpaint_loop
from g4splat.generative.loop_outcome import LoopOutcome, publish_loop
from g4splat.generative.loop_training import surfels_before, train_loop
from g4splat.generative.planes_before import keep_or_restore_planes
from g4splat.generative.reference_views import reference_views
from g4splat.generative.refine_views import PlaneSupervision, consistent_views, plane_supervision
from g4splat.job.context import JobContext
from g4splat.job.layout import planes_published
from g4splat.render.checkpoint import load_checkpoint


class GenerativeLoopStage:
    """Loop `index` (1-based) of the generative loop; its stage name is `loop{index}`."""

    def __init__(self, index: int) -> None:
        if index < 1:
            raise ValueError(f"loop index must be >= 1, got {index}")
        self.index = index
        self.name = f"loop{index}"

    def run(self, ctx: JobContext) -> dict[str, Any]:
        k = self.index
        g = ctx.config.generative
        seconds: dict[str, float] = {}
        start = time.perf_counter()
        if keep_or_restore_planes(ctx.out_dir, k):
            ctx.note(f"loop {k}: run again from the planes it first started with")
        model, _ = load_checkpoint(surfels_before(ctx.out_dir, k))
        references = reference_views(ctx, model)
        counts = ", ".join(f"{kind} for {n}" for kind, n in references.source_counts().items())
        ctx.note(f"loop {k}: training-view depth: {counts}")
        record = files.load_inpaint_record(ctx.out_dir, k)
        if record is None:
            record = inpaint_loop(ctx, k, model, references)
        else:
            ctx.note(f"loop {k}: completions of inpaint request {record.request_id or '(none)'} reused")
        seconds["inpaint_phase"] = time.perf_counter() - start
        ctx.report(0.4, f"{len(record.views)} views generated")

        phase = time.perf_counter()
        current = new_generated_views(ctx, k, record, references)
        earlier = [view for j in range(1, k) for view in earlier_generated_views(ctx.out_dir, j)]
        supervision: PlaneSupervision = {}
        if planes_published(ctx.out_dir) and (current or earlier):
            supervision = plane_supervision(ctx, k, [*earlier, *current])
            # The training views' plane-aware depth was refreshed with the new planes.
            references = reference_views(ctx, model)
        if g.colour_consistency and current:
            current = consistent_views(ctx, current, supervision, references)
        save_generated_views(ctx.out_dir, k, current)
        seconds["views_phase"] = time.perf_counter() - phase
        ctx.report(0.5, "training")

        phase = time.perf_counter()
        summary = train_loop(ctx, k, model, [*earlier, *current], supervision)
        seconds["training"] = time.perf_counter() - phase
        seconds["total"] = time.perf_counter() - start

        outcome = LoopOutcome(
            loop=k,
            inpaint=record,
            depth_sources=references.source_counts(),
            generated_views_trained=len(earlier) + len(current),
            plane_supervised_views=len(supervision),
            colour_consistency=bool(g.colour_consistency and current),
            training=summary,
            seconds=seconds,
        )
        publish_loop(ctx.out_dir, outcome)
        return outcome.stage_result()
