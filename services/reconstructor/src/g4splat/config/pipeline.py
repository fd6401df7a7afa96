"""The composed configuration of one reconstruction job."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from g4splat.charts.config import ChartsConfig
from g4splat.depth_init.config import DepthInitConfig
from g4splat.eval.config import EvalConfig
from g4splat.generative.config import GenerativeConfig
from g4splat.ingest.config import IngestConfig
from g4splat.ingest.single_view.config import SingleViewConfig
from g4splat.mesh.config import MeshConfig
from g4splat.planes.config import PlanesConfig
from g4splat.poses.config import PosesConfig
from g4splat.render.raster_config import RasterConfig
from g4splat.train.config import TrainConfig


class PipelineConfig(BaseModel):
    """Every setting of a job; saved resolved in `manifest.json` so any run can be repeated.

    Sections are added here as stages land; each section's fields carry the paper's values
    as defaults.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    device: str = Field("cpu", description="torch device the stages run on ('cpu' or 'cuda').")
    ingest: IngestConfig = Field(
        default_factory=IngestConfig,
        description="Decoding, orientation, working resolution and video keyframes (ingest stage).",
    )
    single_view: SingleViewConfig = Field(
        default_factory=SingleViewConfig,
        description="The views a diffusion backend generates around a single input photo (ingest stage).",
    )
    poses: PosesConfig = Field(
        default_factory=PosesConfig, description="Training/test views and initial points (poses stage)."
    )
    depth_init: DepthInitConfig = Field(
        default_factory=DepthInitConfig,
        description="Initial per-view depth (Depth Anything V2 or plane-sweep stereo) aligned to the sparse points.",
    )
    charts: ChartsConfig = Field(
        default_factory=ChartsConfig, description="MAtCha chart alignment of the initial depths (charts stage)."
    )
    mesh: MeshConfig = Field(
        default_factory=MeshConfig, description="Surface extraction from rendered depth and mesh cleaning."
    )
    raster: RasterConfig = Field(
        default_factory=RasterConfig, description="2DGS rasterizer backend and thresholds (every stage that renders)."
    )
    eval: EvalConfig = Field(
        default_factory=EvalConfig, description="Metrics against ground truth (g4splat eval)."
    )
    planes: PlanesConfig = Field(
        default_factory=PlanesConfig,
        description="Plane masks, global 3D planes, RANSAC fits and plane-aware depth (planes stage).",
    )
    train: TrainConfig = Field(
        default_factory=TrainConfig,
        description="2DGS surfel training with the 2DGS, MAtCha and G4Splat losses (train stage).",
    )
    generative: GenerativeConfig = Field(
        default_factory=GenerativeConfig,
        description="The generative loop: visibility grid, novel cameras, inpainting and retraining (loop stages).",
    )
