from __future__ import annotations

import numpy as np
import pytest
from ingest_helpers import job, panning_frames, write_video
from PIL import Image

from g4splat.core.errors import UserError
from g4splat.ingest.config import VideoConfig
from g4splat.ingest.keyframes import min_keyframe_gap
from g4splat.ingest.stage import IngestStage
from g4splat.ingest.video import extract_keyframes, score_frames
from g4splat.job.layout import INGESTED_SCENE_DIR

COUNT = 60
BLURRED = {i for i in range(COUNT) if i % 3 != 1}  # two frames in three are smeared


@pytest.fixture(scope="module")
def video(tmp_path_factory):
    return write_video(tmp_path_factory.mktemp("video") / "walk.mp4", panning_frames(COUNT, 96, 64, BLURRED))


def test_sharpness_scores_separate_blurred_frames(video):
    scores = score_frames(video, VideoConfig())
    assert len(scores.sharpness) == COUNT
    sharp = np.array([i not in BLURRED for i in range(COUNT)])
    assert scores.sharpness[sharp].min() > 3 * scores.sharpness[~sharp].max()
    assert np.all(np.diff(scores.times) > 0)


def test_keyframes_are_sharp_and_spaced(video):
    config = VideoConfig(target_frames=8, min_gap_fraction=0.5)
    frames = list(extract_keyframes(video, config))
    indices = [f.index for f in frames]
    assert 7 <= len(frames) <= 8
    assert not set(indices) & BLURRED
    assert np.all(np.diff(indices) >= min_keyframe_gap(COUNT, 8, 0.5))
    assert frames[0].rgb.shape == (64, 96, 3)
    assert all(b.time_s > a.time_s for a, b in zip(frames, frames[1:], strict=False))


def test_ingest_stage_turns_a_video_into_an_image_scene(video, tmp_path):
    ctx = job(video, tmp_path, ingest={"max_image_size": 48, "video": {"target_frames": 6}})
    summary = IngestStage().run(ctx)
    images = sorted((tmp_path / INGESTED_SCENE_DIR / "images").iterdir())
    assert summary["input"] == "video" and summary["images"] == len(images) >= 5
    assert [k["name"] for k in summary["keyframes"]] == [p.name for p in images]
    assert not {k["frame"] for k in summary["keyframes"]} & BLURRED
    with Image.open(images[0]) as im:
        assert im.size == (48, 32)
    assert not (tmp_path / INGESTED_SCENE_DIR / "sparse").exists()


def test_a_broken_video_is_a_user_error(tmp_path):
    bad = tmp_path / "broken.mp4"
    bad.write_bytes(b"\x00\x00\x00\x18ftypmp42" + b"\x00" * 100)
    with pytest.raises(UserError, match="video") as err:
        IngestStage().run(job(bad, tmp_path / "out"))
    assert err.value.code == "bad_video"
