"""Settings of the procedural benchmark rooms (`g4splat scene synth`).

The rooms stand in for Replica, which G4Splat evaluates on (100 views per scene, 5/10/15
training views, the other 85 for testing); the numbers below are chosen to look like a
Replica room captured by hand, not taken from a paper.
"""

from __future__ import annotations

from enum import Enum

from pydantic import BaseModel, ConfigDict, Field, model_validator

Range = tuple[float, float]


class RoomKind(str, Enum):
    """Which furniture pool a room is furnished from."""

    LIVING = "living"
    OFFICE = "office"
    BEDROOM = "bedroom"


def _check_range(name: str, value: Range) -> None:
    low, high = value
    if not low <= high:
        raise ValueError(f"{name} must be (low, high) with low <= high, got {value}")


class SynthConfig(BaseModel):
    """Everything that shapes a generated scene except its kind and seed."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    width: int = Field(640, gt=0, description="Image width in pixels (Replica renders: 640).")
    height: int = Field(480, gt=0, description="Image height in pixels (Replica renders: 480).")
    views: int = Field(
        100, gt=0, description="Views along the camera path; G4Splat's protocol uses 100."
    )
    train_view_counts: tuple[int, ...] = Field(
        (5, 10, 15),
        description="Nested training-set sizes, one split-N.json each (G4Splat: 5, 10, 15).",
    )
    default_train_views: int = Field(
        5, description="Training-set size written as split.json (the paper's headline setting)."
    )

    fov_x_degrees: Range = Field(
        (60.0, 70.0), description="Horizontal field of view, drawn once per scene (degrees)."
    )
    principal_point_jitter: float = Field(
        0.01,
        ge=0.0,
        le=0.1,
        description="Largest offset of the principal point from the image centre, as a "
        "fraction of the image size, like a real lens' calibration.",
    )

    room_width_m: Range = Field((4.6, 6.4), description="Main room extent along x (metres).")
    room_depth_m: Range = Field((4.2, 5.8), description="Main room extent along y (metres).")
    room_height_m: Range = Field((2.6, 3.0), description="Floor to ceiling (metres).")
    alcove_width_m: Range = Field((1.2, 2.0), description="Opening of the alcove (metres).")
    alcove_depth_m: Range = Field((0.8, 1.4), description="How far the alcove recedes (metres).")
    doorway_height_m: float = Field(
        2.1, gt=0.0, description="Height of the alcove opening when it has a lintel (metres)."
    )

    furniture_count: tuple[int, int] = Field(
        (8, 15), description="Fewest and most furniture pieces in the room."
    )
    min_walkable_area_m2: float = Field(
        7.0,
        gt=0.0,
        description="Floor area the camera can walk on that furnishing must leave (m^2).",
    )
    min_open_radius_m: float = Field(
        0.6,
        gt=0.0,
        description="Furnishing must leave a walkable disc of this radius (metres), so the "
        "camera can turn around in the open.",
    )
    wall_art_count: tuple[int, int] = Field(
        (1, 3), description="Fewest and most framed pictures hung on the walls."
    )

    light_count: tuple[int, int] = Field(
        (2, 4), description="Point lights under the ceiling, fewest and most."
    )
    light_falloff_m: float = Field(
        3.0,
        gt=0.0,
        description="Distance at which a light's irradiance halves: I / (1 + (d / falloff)^2).",
    )
    ambient: float = Field(0.3, ge=0.0, description="Ambient irradiance, relative to the lights.")
    shadows: bool = Field(True, description="Cast occlusion rays to the lights for shadows.")

    camera_height_m: Range = Field(
        (1.2, 1.7), description="Height of the handheld camera above the floor (metres)."
    )
    view_spacing_m: float = Field(
        0.1, gt=0.0, description="Path length walked between consecutive views (metres)."
    )
    yaw_sweep_degrees: float = Field(
        12.0,
        ge=0.0,
        description="Amplitude of a slow look-around sweep added to the planned viewing yaw.",
    )
    yaw_sweep_period_views: float = Field(
        32.0, gt=0.0, description="Views per full look-around sweep."
    )
    look_around_turns: float = Field(
        1.5,
        ge=0.0,
        description="Full turns a preferred viewing direction makes along the path, so the "
        "views cover every side of the room.",
    )
    pitch_degrees: Range = Field(
        (-22.0, -6.0), description="Camera pitch (negative looks down), a smooth wander."
    )
    roll_jitter_degrees: float = Field(2.5, ge=0.0, description="Largest handheld roll.")
    wall_margin_m: float = Field(
        0.6, gt=0.0, description="Closest the camera path comes to a wall (metres)."
    )
    furniture_margin_m: float = Field(
        0.45, gt=0.0, description="Closest the camera path comes to a furniture footprint."
    )
    min_clearance_m: float = Field(
        0.3,
        gt=0.0,
        description="Every view's nearest visible surface is at least this far (z-depth), "
        "and so is every camera centre from the mesh (metres).",
    )
    path_attempts: int = Field(
        40, gt=0, description="Camera paths tried before the generator gives up."
    )

    @model_validator(mode="after")
    def _check(self) -> SynthConfig:
        for name in (
            "fov_x_degrees",
            "room_width_m",
            "room_depth_m",
            "room_height_m",
            "alcove_width_m",
            "alcove_depth_m",
            "camera_height_m",
            "pitch_degrees",
        ):
            _check_range(name, getattr(self, name))
        for name in ("furniture_count", "wall_art_count", "light_count"):
            _check_range(name, getattr(self, name))
        counts = self.train_view_counts
        if not counts or list(counts) != sorted(set(counts)) or counts[0] <= 0:
            raise ValueError(f"train_view_counts must be increasing and positive, got {counts}")
        if counts[-1] >= self.views:
            raise ValueError(
                f"views ({self.views}) must exceed the largest training set ({counts[-1]})"
            )
        if self.default_train_views not in counts:
            raise ValueError(f"default_train_views must be one of {counts}")
        if self.room_height_m[0] <= self.doorway_height_m:
            raise ValueError("doorway_height_m must be below the lowest ceiling")
        if self.camera_height_m[1] >= self.room_height_m[0] - self.min_clearance_m:
            raise ValueError("camera_height_m must leave min_clearance_m below the ceiling")
        return self
