"""A contact sheet: thumbnails of a scene's views in a grid, each labelled with its name."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np
from g4splat_shared.scene_io import Scene
from PIL import Image, ImageDraw, ImageFont

_LABEL_HEIGHT = 16
_GAP = 4
_BACKGROUND = (24, 24, 24)
_TEXT = (235, 235, 235)
_TRAIN_BORDER = (255, 170, 0)


@dataclass(frozen=True)
class Thumbnail:
    """One view on the sheet. image: [H, W, 3] uint8; highlighted: framed (training view)."""

    name: str
    image: np.ndarray
    highlighted: bool = False


def contact_sheet(
    thumbnails: Sequence[Thumbnail], columns: int = 10, thumb_width: int = 192
) -> Image.Image:
    """Lay thumbnails out row by row, `columns` wide, each scaled to `thumb_width` pixels
    wide with its name underneath; highlighted ones get an orange frame."""
    if not thumbnails:
        raise ValueError("a contact sheet needs at least one image")
    h0, w0 = thumbnails[0].image.shape[:2]
    thumb_height = max(1, round(thumb_width * h0 / w0))
    columns = max(1, min(columns, len(thumbnails)))
    rows = -(-len(thumbnails) // columns)
    cell_w, cell_h = thumb_width + _GAP, thumb_height + _LABEL_HEIGHT + _GAP
    sheet = Image.new("RGB", (columns * cell_w + _GAP, rows * cell_h + _GAP), _BACKGROUND)
    draw = ImageDraw.Draw(sheet)
    font = ImageFont.load_default(size=12)
    for i, thumb in enumerate(thumbnails):
        x = _GAP + (i % columns) * cell_w
        y = _GAP + (i // columns) * cell_h
        small = Image.fromarray(thumb.image).resize((thumb_width, thumb_height), Image.LANCZOS)
        sheet.paste(small, (x, y))
        if thumb.highlighted:
            draw.rectangle(
                [x, y, x + thumb_width - 1, y + thumb_height - 1], outline=_TRAIN_BORDER, width=3
            )
        draw.text((x + 2, y + thumb_height + 1), thumb.name, fill=_TEXT, font=font)
    return sheet


class ViewSelection(str, Enum):
    """Which views of a scene go on the sheet."""

    ALL = "all"
    TRAIN = "train"
    TEST = "test"


def scene_thumbnails(scene: Scene, selection: ViewSelection = ViewSelection.ALL) -> list[Thumbnail]:
    """The scene's views chosen by `selection`, training views (split.json) highlighted.

    Raises:
        ValueError: `train` or `test` asked of a scene without split.json.
    """
    selection = ViewSelection(selection)
    if selection != ViewSelection.ALL and scene.split is None:
        raise ValueError(
            f"scene {scene.root} has no split.json to pick {selection.value} views from"
        )
    train = set(scene.train_names()) if scene.split is not None else set()
    names = {
        ViewSelection.ALL: scene.image_names,
        ViewSelection.TRAIN: sorted(train),
        ViewSelection.TEST: sorted(scene.test_names()),
    }[selection]
    return [Thumbnail(n, scene.read_image(n), n in train) for n in names]
