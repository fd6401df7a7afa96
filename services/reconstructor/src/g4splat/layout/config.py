"""`config.planes.layout`: single-view room structure for the views stereo left bare.

Not in the G4Splat paper (its monocular depth fills those views); the defaults are ours,
chosen on the procedural rooms. Distances in metres are multiplied by the scene's unit scale.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class LayoutConfig(BaseModel):
    """Which views get a layout and how it is built."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    enabled: bool = Field(True, description="Build layout depth for the views that need it.")
    max_measured_share: float = Field(
        0.5,
        ge=0.0,
        le=1.0,
        description="A training view whose measured (stereo) depth covers less than this share of "
        "its pixels gets a layout; its layout depth supervises only where nothing measured or "
        "plane-fitted does.",
    )
    min_segment_length: float = Field(
        0.03,
        gt=0.0,
        description="LSD segments shorter than this fraction of the image diagonal are dropped.",
    )
    vp_tolerance_deg: float = Field(
        2.0, gt=0.0, le=20.0, description="A segment points at a vanishing point within this angle."
    )
    theta_step_deg: float = Field(0.25, gt=0.0, le=5.0, description="Search step of the horizontal axes.")
    refine_iterations: int = Field(5, ge=0, description="Gauss-Newton steps of the Manhattan frame.")
    max_up_change_deg: float = Field(
        3.0,
        ge=0.0,
        description="The frame's refinement may tilt the poses stage's up direction by at most this.",
    )
    plane_weight: float = Field(
        0.5, ge=0.0, description="Vertical global planes' vote for the horizontal axes, relative to all segments."
    )
    sweep_step: float = Field(3.0, gt=0.0, description="Pixels per step of a line sweep.")
    max_sweep: float = Field(
        0.5, gt=0.0, description="A sweep travels at most this fraction of the image diagonal."
    )
    block_width: int = Field(3, ge=1, description="Pixels the segments that stop a sweep are drawn with.")
    gap_width: int = Field(
        7,
        ge=0,
        description="Unswept gaps up to this many pixels wide between pixels of one orientation take "
        "it (the dark lines of tiles and panels, which LSD splits at every crossing).",
    )
    superpixel_scale: float = Field(
        150.0,
        gt=0.0,
        description="Felzenszwalb's k of the layout's superpixels (colour only, unit weight): finer than "
        "the planes' (scale 500, colour weight 0.2), whose segments hold whole walls and, on a view "
        "without depth, often the whole image.",
    )
    min_labelled: float = Field(
        0.2,
        ge=0.0,
        le=1.0,
        description="A superpixel takes an orientation when at least this share of it was swept ...",
    )
    min_majority: float = Field(
        0.7, gt=0.5, le=1.0, description="... and at least this share of the swept pixels agree."
    )
    swept_support: float = Field(
        0.25,
        ge=0.0,
        le=1.0,
        description="Support of a pixel labelled by the sweeps alone (its superpixel took no "
        "orientation: superpixels split at every dark line of a tiled floor). Below "
        "`min_confidence`, so such pixels get layout depth but do not supervise: measured on the "
        "living room, they are mostly wrong.",
    )
    min_contacts: float = Field(
        0.025,
        gt=0.0,
        lt=1.0,
        description="Contact columns a vertical piece or area needs for an offset, as a fraction of the "
        "image width (16 columns at 640): narrower strips at the image border meet a few pixels of "
        "mislabelled floor or ceiling and get far-off planes.",
    )
    min_contact_share: float = Field(
        0.5,
        ge=0.0,
        le=1.0,
        description="A superpixel piece takes an offset of its own only with contacts in this share of "
        "the columns it spans; otherwise the connected area of its orientation gives it one.",
    )
    max_relative_spread: float = Field(
        0.05,
        gt=0.0,
        description="Contact offsets scattered by more (median absolute deviation over the camera's "
        "distance to the plane) are not one plane: the piece gets no offset of its own.",
    )
    snap_distance_m: float = Field(
        0.15, ge=0.0, description="Metres; a wall this close to a global plane of its normal takes its offset."
    )
    snap_angle_deg: float = Field(10.0, gt=0.0, le=45.0, description="Normal tolerance of snapping.")
    connected_confidence: float = Field(
        0.7,
        ge=0.0,
        le=1.0,
        description="Confidence factor of a piece whose offset comes from the connected area of its "
        "orientation (it touches neither floor nor ceiling itself).",
    )
    edge_band: float = Field(
        0.05,
        ge=0.0,
        le=1.0,
        description="Floor (ceiling) areas that place walls must reach this share of the image height "
        "from its bottom (top) edge: the floor runs under the camera, a table top does not.",
    )
    detached_confidence: float = Field(
        0.5, ge=0.0, le=1.0, description="Confidence factor of floor and ceiling areas that do not."
    )
    box_tolerance: float = Field(
        0.03,
        ge=0.0,
        description="Layout depth beyond the room's box (floor, ceiling, outermost walls) by more "
        "than this fraction is a labelling error and is dropped.",
    )
    camera_height_range_m: tuple[float, float] = Field(
        (1.1, 1.9),
        description="Metres the floor lies below the cameras' median height in a handheld capture: "
        "measured pixels labelled floor outside this band (table tops, seats) do not place it.",
    )
    assumed_camera_height_m: float = Field(
        1.45,
        gt=0.0,
        description="Metres above the floor of a handheld camera, used only when no view measured "
        "the floor (then the floor's confidence is `assumed_floor_confidence`).",
    )
    assumed_floor_confidence: float = Field(0.5, ge=0.0, le=1.0)
    measured_floor_confidence: float = Field(
        0.9,
        ge=0.0,
        le=1.0,
        description="Confidence of a floor height taken from measured pixels the layout labels floor "
        "(no global floor plane).",
    )
    min_floor_area_m2: float = Field(
        0.5, ge=0.0, description="Horizontal global planes smaller than this do not count as floor or ceiling."
    )
    max_disagreement: float = Field(
        0.1,
        gt=0.0,
        description="A superpixel whose layout depth is off the view's measured or plane depth by more "
        "than this (median relative difference) gets no layout depth at all.",
    )
    min_confidence: float = Field(
        0.3,
        ge=0.0,
        le=1.0,
        description="Layout pixels below this confidence do not supervise (they stay FILLED), on "
        "superpixels whose measured or plane depth confirms the layout ...",
    )
    min_unchecked_confidence: float = Field(
        0.75,
        ge=0.0,
        le=1.0,
        description="... and below this on superpixels with nothing to check the layout against (on "
        "the office's view without any depth, pixels at 0.6 were 100 % off: wall pieces placed by "
        "a table top taken for floor).",
    )
