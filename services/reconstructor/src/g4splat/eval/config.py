"""Settings of the evaluation (`g4splat eval` and the pipeline's eval stage)."""

from __future__ import annotations

from enum import Enum
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field


class MeshProtocol(str, Enum):
    """How points are taken from the meshes before nearest-neighbour distances.

    REFERENCE: mesh vertices after a voxel downsample for distances and area-uniform samples
    for normals, as the released evaluation code of G4Splat / MonoSDF / Atlas does.
    SAMPLES: the same number of area-uniform samples on both meshes for everything, which does
    not depend on how finely either mesh is tessellated.
    """

    REFERENCE = "reference"
    SAMPLES = "samples"
    BOTH = "both"

    def members(self) -> tuple[MeshProtocol, ...]:
        """The concrete protocols this choice stands for (BOTH expands to the two)."""
        if self is MeshProtocol.BOTH:
            return (MeshProtocol.REFERENCE, MeshProtocol.SAMPLES)
        return (self,)


class LpipsInputRange(str, Enum):
    """What range LPIPS-VGG is fed.

    UNIT: RGB in [0, 1] straight into LPIPS's channel normalisation, as `lpipsPyTorch` in the
    3DGS / 2DGS / G4Splat metric scripts does (the numbers in their tables).
    SIGNED: RGB mapped to [-1, 1] first, as the official `lpips` package expects.
    """

    UNIT = "unit"
    SIGNED = "signed"


class EvalConfig(BaseModel):
    """Thresholds, sample counts and windows of the evaluation; defaults from the papers."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    protocol: MeshProtocol = Field(
        MeshProtocol.BOTH, description="Mesh protocol(s) reported: reference, samples or both."
    )
    fscore_threshold_m: float = Field(
        0.05,
        gt=0,
        description="Distance under which a point counts as matched for precision / recall / "
        "F-score, in metres (G4Splat, MonoSDF: 5 cm).",
    )
    room_margin_m: float = Field(
        0.05,
        ge=0,
        description="Ours: mesh area farther than this outside the ground truth's bounding box counts "
        "as outside the room, in metres (the F-score threshold).",
    )
    downsample_voxel_m: float = Field(
        0.02,
        gt=0,
        description="Voxel size of the vertex downsample of the reference protocol, in metres "
        "(G4Splat / MonoSDF / Atlas eval code: 2 cm).",
    )
    normal_samples: int = Field(
        200_000,
        gt=0,
        description="Area-uniform samples per mesh for the normal metrics of the reference "
        "protocol (G4Splat eval code: 200,000).",
    )
    samples: int = Field(
        1_000_000,
        gt=0,
        description="Area-uniform samples per mesh for every metric of the samples protocol.",
    )
    ssim_window: int = Field(
        11, gt=1, description="Side of the Gaussian SSIM window in pixels (3DGS / 2DGS: 11)."
    )
    ssim_sigma: float = Field(
        1.5, gt=0, description="Standard deviation of the SSIM window in pixels (3DGS / 2DGS: 1.5)."
    )
    lpips_input: LpipsInputRange = Field(
        LpipsInputRange.UNIT, description="Input range fed to LPIPS-VGG (see LpipsInputRange)."
    )
    weights_dir: Path | None = Field(
        None,
        description="Folder of model weights; LPIPS-VGG reads <weights_dir>/lpips_vgg/. The CLI "
        "falls back to $G4SPLAT_WEIGHTS_DIR; without either LPIPS is reported absent.",
    )
