"""`config.ingest`: decoding, orienting and resizing the input, and video keyframe choice."""

from __future__ import annotations

from g4splat_shared.input_policy import InputLimits
from pydantic import BaseModel, ConfigDict, Field


class VideoConfig(BaseModel):
    """Keyframes of a video input: the sharpest frame of each of `target_frames` equal stretches."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    target_frames: int = Field(
        40,
        ge=2,
        description="Keyframes kept from a video (fewer when the video has fewer frames). Not from a "
        "paper: enough overlap for sequential SfM on a room walk-through.",
    )
    min_gap_fraction: float = Field(
        0.5,
        ge=0.0,
        le=1.0,
        description="Two kept frames are at least this fraction of the even spacing (frames / "
        "target_frames) apart, so that sharp frames cannot bunch up.",
    )
    sharpness_width: int = Field(
        480,
        ge=32,
        description="Frames are scaled to this width (pixels) before the variance of the Laplacian "
        "is measured, so that sharpness compares content, not resolution.",
    )


class IngestConfig(BaseModel):
    """The ingest stage: any accepted input becomes a scene folder at the working resolution."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    max_image_size: int = Field(
        1600,
        ge=16,
        description="Longer image side in pixels after ingest; larger images are downscaled, cameras "
        "rescaled with them. The 2DGS/3DGS reference code downscales images wider than 1600 px to "
        "1600 px wide; here the longer side is capped so that portrait photos match landscape ones.",
    )
    min_images: int = Field(
        2, ge=2, description="Fewer readable images than this is an error (two views are one stereo pair)."
    )
    jpeg_quality: int = Field(95, ge=50, le=100, description="JPEG quality of resized photos and video keyframes.")
    max_unpacked_bytes: int = Field(
        8 << 30, ge=1 << 20, description="A zip that unpacks to more than this many bytes is refused."
    )
    # The limits below default to the API's (`g4splat.core.settings.Settings`), so that a job the
    # API accepted passes ingest and `g4splat run` refuses what the API refuses.
    max_files: int = Field(500, gt=0, description="Most entries in one zip, or photos in one photo set.")
    max_file_bytes: int = Field(200 << 20, gt=0, description="Largest single photo or zip entry, bytes.")
    max_image_pixels: int = Field(50_000_000, gt=0, description="Most pixels (width x height) of one photo.")
    max_zip_ratio: float = Field(
        200.0, gt=1, description="Largest uncompressed/compressed size ratio of a zip entry; above it looks like a zip bomb."
    )
    video: VideoConfig = Field(default_factory=VideoConfig)

    def input_limits(self) -> InputLimits:
        """The input policy's limits (`g4splat_shared.input_policy`) of this config."""
        return InputLimits(
            max_files=self.max_files,
            max_file_bytes=self.max_file_bytes,
            max_total_bytes=self.max_unpacked_bytes,
            max_image_pixels=self.max_image_pixels,
            max_zip_ratio=self.max_zip_ratio,
        )
