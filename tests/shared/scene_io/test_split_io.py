from __future__ import annotations

import json
from pathlib import Path

import pytest
from g4splat_shared.scene_io.split import Split, read_split, write_split


def test_round_trip_keeps_order(tmp_path: Path) -> None:
    split = Split(train=["b.jpg", "a.jpg", "c d.png"], test=["z.jpg"])
    write_split(tmp_path / "split.json", split)
    assert read_split(tmp_path / "split.json") == split
    assert json.loads((tmp_path / "split.json").read_text()) == {
        "train": ["b.jpg", "a.jpg", "c d.png"], "test": ["z.jpg"],
    }


def test_missing_list_is_empty_and_extra_keys_are_ignored(tmp_path: Path) -> None:
    (tmp_path / "s.json").write_text('{"train": ["a.jpg"], "note": "x"}')
    assert read_split(tmp_path / "s.json") == Split(train=["a.jpg"], test=[])


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ('{"train": ["a.jpg"], "test": ["a.jpg"]}', "both train and test"),
        ('{"train": ["a.jpg", "a.jpg"]}', "twice"),
        ('{"train": "a.jpg"}', "must be a list"),
        ('{"train": [1]}', "non-empty image names"),
        ('["a.jpg"]', "expected an object"),
        ("{", "not valid JSON"),
    ],
)
def test_invalid_splits(tmp_path: Path, content: str, message: str) -> None:
    path = tmp_path / "split.json"
    path.write_text(content)
    with pytest.raises(ValueError, match=message):
        read_split(path)
