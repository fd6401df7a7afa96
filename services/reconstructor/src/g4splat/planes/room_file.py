"""`work/planes/room.json`: the room's floor and ceiling heights along its up axis.

Written by the planes stage from the heights the layout uses (`layout_views.room_heights`:
the global floor plane, else the lowest level of the measured pixels labelled floor, else the
camera heights), read by the mesh stage, which crops what lies below the floor.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from g4splat_shared.atomic import atomic_write_json

from g4splat.job.layout import PLANES_DIR

ROOM_FILE = "room.json"
MEASURED_FLOOR_SOURCES = ("global planes", "measured floor pixels")
"""Floor heights from measurement; one from the camera heights is an assumption."""


@dataclass(frozen=True)
class RoomHeightsFile:
    """Heights along `up` (up . X), scene units.

    Attributes:
        up: [3] world unit up axis; floor, ceiling: heights or None when unknown;
        floor_from: where the floor came from; unit_scale: scene units per metre.
    """

    up: np.ndarray
    floor: float | None
    ceiling: float | None
    floor_from: str
    unit_scale: float

    @property
    def floor_measured(self) -> bool:
        return self.floor is not None and self.floor_from in MEASURED_FLOOR_SOURCES


def room_path(out_dir: Path) -> Path:
    return Path(out_dir) / PLANES_DIR / ROOM_FILE


def save_room(out_dir: Path, room: RoomHeightsFile) -> Path:
    return atomic_write_json(
        room_path(out_dir),
        {
            "up": [float(v) for v in room.up],
            "floor": room.floor,
            "ceiling": room.ceiling,
            "floor_from": room.floor_from,
            "unit_scale": room.unit_scale,
        },
    )


def load_room(out_dir: Path) -> RoomHeightsFile | None:
    """The room's heights, or None when the planes stage wrote none (no planes, older job)."""
    path = room_path(out_dir)
    if not path.is_file():
        return None
    doc = json.loads(path.read_text())
    return RoomHeightsFile(
        up=np.asarray(doc["up"], dtype=np.float64),
        floor=doc["floor"],
        ceiling=doc["ceiling"],
        floor_from=doc["floor_from"],
        unit_scale=float(doc["unit_scale"]),
    )
