"""`config.ingest`: decoding, orienting and resizing the input, and video keyframe choice."""

from __future__ import annotations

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
    video: VideoConfig = Field(default_factory=VideoConfig)
