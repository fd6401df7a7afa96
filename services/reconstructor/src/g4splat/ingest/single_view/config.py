"""`config.single_view`: how the views around a single photo are placed and generated."""

from __future__ import annotations

from enum import Enum

from pydantic import BaseModel, ConfigDict, Field


class CameraPath(str, Enum):
    """Where the generated cameras go.

    ORBIT: around the centre, about the photo's up axis, each camera looking at the centre
    (SEVA's `orbit` trajectory prior, its default for one image).
    SPIRAL: forward-facing, the camera circles in its image plane with a little depth motion,
    looking at the centre (SEVA's `spiral`): views stay close to the photo.
    """

    ORBIT = "orbit"
    SPIRAL = "spiral"


class SingleViewConfig(BaseModel):
    """The views generated around a single input photo."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    views: int = Field(
        20,
        ge=2,
        le=200,
        description="Generated views. 20 plus the photo fill SEVA's 21 frames, so one forward makes them all.",
    )
    path: CameraPath = Field(CameraPath.ORBIT, description="The camera path of the generated views.")
    orbit_degrees: float = Field(
        360.0, gt=0.0, le=360.0, description="Arc of the orbit (SEVA's orbit prior goes all the way round)."
    )
    spiral_radius: float = Field(
        0.25, gt=0.0, description="Spiral radius as a fraction of the distance to the centre."
    )
    centre_distance: float = Field(
        2.0,
        gt=0.0,
        description="Distance from the photo's camera to the centre of the path along its optical axis, in "
        "scene units: one photo gives no scale (SEVA's camera_scale 2.0 puts its first camera this far "
        "from the cameras' centre).",
    )
    default_fov_degrees: float = Field(
        54.0,
        gt=1.0,
        lt=179.0,
        description="Field of view along the longer image side when the photo's EXIF has no focal length "
        "(SEVA's default, 54 degrees).",
    )
    steps: int = Field(50, ge=1, description="Denoising steps of the generating backend (SEVA and See3D: 50).")
    prior_points: int = Field(
        4096,
        ge=16,
        description="Initial points: the photo's pixels on the plane through the centre facing the camera "
        "(the only geometry one photo gives without a depth model), subsampled to about this many.",
    )
