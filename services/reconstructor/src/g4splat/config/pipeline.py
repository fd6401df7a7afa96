"""The composed configuration of one reconstruction job."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class PipelineConfig(BaseModel):
    """Every setting of a job; saved resolved in `manifest.json` so any run can be repeated.

    Sections are added here as stages land; each section's fields carry the paper's values
    as defaults.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    device: str = Field("cpu", description="torch device the stages run on ('cpu' or 'cuda').")
