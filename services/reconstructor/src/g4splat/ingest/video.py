"""Video input: decode with PyAV, score every frame's sharpness, keep the chosen keyframes.

Two passes over the file: the first measures sharpness (on small grey frames), the second
decodes again and keeps only the picked frames, so memory stays at one frame whatever the
video's length.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np

from g4splat.core.errors import UserError
from g4splat.ingest.config import VideoConfig
from g4splat.ingest.keyframes import laplacian_variance, min_keyframe_gap, select_keyframes


@dataclass(frozen=True)
class Keyframe:
    """A kept frame: its index in decoding order, its time, its sharpness and its image."""

    index: int
    time_s: float
    sharpness: float
    rgb: np.ndarray


@dataclass(frozen=True)
class FrameScores:
    """Per-frame measurements of the first pass: [N] times (seconds) and sharpness."""

    times: np.ndarray
    sharpness: np.ndarray


def _av() -> ModuleType:
    try:
        import av
    except ImportError as err:
        raise ImportError("video input needs PyAV: pip install 'g4splat-reconstructor[geometry]' (av)") from err
    return av


def _frames(path: Path) -> Iterator:
    """Decoded video frames of the first video stream, in order."""
    av = _av()
    try:
        container = av.open(str(path))
    except (av.error.FFmpegError, OSError) as exc:
        raise UserError(f"cannot open video {path.name}: {exc}", code="bad_video") from None
    with container:
        if not container.streams.video:
            raise UserError(f"{path.name} has no video stream", code="bad_video")
        stream = container.streams.video[0]
        stream.thread_type = "AUTO"
        try:
            yield from container.decode(stream)
        except av.error.FFmpegError as exc:
            raise UserError(f"cannot decode video {path.name}: {exc}", code="bad_video") from None


def _upright(rgb: np.ndarray, rotation_degrees: float) -> np.ndarray:
    """The frame as it is meant to be shown: the display matrix rotates it counter-clockwise."""
    quarter_turns = int(round(rotation_degrees / 90.0)) % 4
    return np.ascontiguousarray(np.rot90(rgb, quarter_turns)) if quarter_turns else rgb


def score_frames(path: Path, config: VideoConfig, progress: Callable[[int], None] | None = None) -> FrameScores:
    """First pass: time and sharpness of every frame (grey, scaled to `config.sharpness_width`)."""
    times, sharpness = [], []
    for i, frame in enumerate(_frames(path)):
        width = min(config.sharpness_width, frame.width)
        height = max(3, round(frame.height * width / frame.width))
        gray = frame.reformat(width=width, height=height, format="gray").to_ndarray()
        sharpness.append(laplacian_variance(gray))
        times.append(float(frame.time) if frame.time is not None else float(i))
        if progress is not None and i % 50 == 0:
            progress(i)
    return FrameScores(times=np.array(times), sharpness=np.array(sharpness))


def extract_keyframes(
    path: Path, config: VideoConfig, progress: Callable[[str], None] | None = None
) -> Iterator[Keyframe]:
    """The keyframes of the video at `path`, upright, in order (see `select_keyframes`).

    Raises:
        UserError: the file cannot be opened or decoded, or has no frames.
    """
    scores = score_frames(path, config, (lambda i: progress(f"frame {i}")) if progress else None)
    count = len(scores.sharpness)
    if count == 0:
        raise UserError(f"{path.name} has no decodable frames", code="bad_video")
    gap = min_keyframe_gap(count, config.target_frames, config.min_gap_fraction)
    wanted = select_keyframes(scores.sharpness, config.target_frames, gap)
    pending = set(wanted)
    with contextlib.closing(_frames(path)) as frames:
        for i, frame in enumerate(frames):
            if i in pending:
                pending.discard(i)
                rgb = _upright(frame.to_ndarray(format="rgb24"), frame.rotation or 0)
                yield Keyframe(index=i, time_s=float(scores.times[i]), sharpness=float(scores.sharpness[i]), rgb=rgb)
                if progress is not None:
                    progress(f"keyframe {i}")
            if not pending:
                break
