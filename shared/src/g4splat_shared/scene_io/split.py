"""split.json: which images of a scene train and which are held out for evaluation."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from g4splat_shared.atomic import atomic_write_json


@dataclass(frozen=True)
class Split:
    """Image names (file names inside images/); a name is in at most one list."""

    train: list[str] = field(default_factory=list)
    test: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        for label, names in (("train", self.train), ("test", self.test)):
            if not all(isinstance(n, str) and n for n in names):
                raise ValueError(f"split {label} must be a list of non-empty image names")
            if len(set(names)) != len(names):
                raise ValueError(f"split {label} lists an image twice")
        both = set(self.train) & set(self.test)
        if both:
            raise ValueError(f"images in both train and test: {sorted(both)[:5]}")


def read_split(path: Path) -> Split:
    """Read {"train": [...], "test": [...]}; a missing list is empty, other keys are ignored."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not valid JSON ({err})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected an object with 'train' and 'test' lists")
    lists = {}
    for key in ("train", "test"):
        value = data.get(key, [])
        if not isinstance(value, list):
            raise ValueError(f"{path}: '{key}' must be a list of image names")
        lists[key] = value
    try:
        return Split(train=lists["train"], test=lists["test"])
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None


def write_split(path: Path, split: Split) -> None:
    atomic_write_json(path, {"train": list(split.train), "test": list(split.test)})
