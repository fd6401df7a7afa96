"""Phase 6 of a loop: what it did, published as `work/loop{k}/loop.json`, in the HTML report
and as the stage's result in the manifest."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from g4splat.generative import files
from g4splat.generative.files import InpaintRecord
from g4splat.generative.report import write_report


@dataclass(frozen=True)
class LoopOutcome:
    """One finished loop.

    Attributes:
        loop: its index; inpaint: its inpaint record; depth_sources: how many training views
        took their depth from each source; generated_views_trained: this loop's and earlier
        loops' views; plane_supervised_views: those with plane-aware supervision;
        colour_consistency: whether the new views' colours were made consistent; training:
        the training's summary; seconds: time per phase.
    """

    loop: int
    inpaint: InpaintRecord
    depth_sources: dict[str, int]
    generated_views_trained: int
    plane_supervised_views: int
    colour_consistency: bool
    training: dict[str, Any]
    seconds: dict[str, float]

    def to_json(self) -> dict[str, Any]:
        """The loop record (`loop.json`)."""
        return {
            "loop": self.loop,
            "inpaint": self.inpaint.to_json(),
            "depth_sources": self.depth_sources,
            "generated_views_trained": self.generated_views_trained,
            "plane_supervised_views": self.plane_supervised_views,
            "colour_consistency": self.colour_consistency,
            "training": self.training,
            "seconds": self.seconds,
        }

    def stage_result(self) -> dict[str, Any]:
        """What the stage returns to the manifest."""
        record = self.inpaint
        return {
            "views": len(record.views),
            "candidates": record.candidates,
            "request_id": record.request_id,
            "inpainter": record.backend,
            "depth_sources": self.depth_sources,
            "generated_views_trained": self.generated_views_trained,
            **{f"train_{key}": value for key, value in self.training.items()},
        }


def publish_loop(out_dir: Path, outcome: LoopOutcome) -> None:
    """Save the loop record and rewrite the report with every loop so far."""
    files.save_loop_record(out_dir, outcome.loop, outcome.to_json())
    write_report(out_dir)
