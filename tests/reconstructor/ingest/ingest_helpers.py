"""Inputs for the ingest tests: textured photos, videos with blurred frames, a job context."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from g4splat_shared.enums import Method, Preset
from PIL import Image
from scipy import ndimage

from g4splat.config import resolve_config
from g4splat.job.context import JobContext


def texture(seed: int, width: int, height: int) -> np.ndarray:
    """[H, W, 3] uint8 smooth-ish random texture (detail at several scales)."""
    rng = np.random.default_rng(seed)
    out = np.zeros((height, width, 3))
    for sigma, weight in ((8.0, 1.0), (2.0, 0.6), (0.7, 0.4)):
        out += weight * ndimage.gaussian_filter(rng.uniform(0, 1, (height, width, 3)), (sigma, sigma, 0))
    out = (out - out.min()) / np.ptp(out)
    return (out * 255).astype(np.uint8)


def write_photos(folder: Path, names: list[str], width: int = 64, height: int = 48) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, name in enumerate(names):
        Image.fromarray(texture(i, width, height)).save(folder / name)
        paths.append(folder / name)
    return paths


def write_video(path: Path, frames: list[np.ndarray], fps: int = 24, codec: str = "libx264") -> Path:
    """Encode [H, W, 3] uint8 frames (even sizes) at high quality."""
    import av

    height, width = frames[0].shape[:2]
    with av.open(str(path), "w") as container:
        stream = container.add_stream(codec, rate=fps)
        stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
        if codec == "libx264":
            stream.options = {"crf": "12"}
        for rgb in frames:
            for packet in stream.encode(av.VideoFrame.from_ndarray(rgb, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return path


def panning_frames(count: int, width: int, height: int, blurred: set[int], seed: int = 0) -> list[np.ndarray]:
    """A camera panning over a texture, 3 px per frame; the `blurred` frames are smeared."""
    wide = texture(seed, width + 3 * count, height)
    frames = []
    for i in range(count):
        frame = wide[:, 3 * i : 3 * i + width]
        if i in blurred:
            frame = ndimage.gaussian_filter(frame.astype(np.float64), (3.0, 3.0, 0)).astype(np.uint8)
        frames.append(np.ascontiguousarray(frame))
    return frames


def job(input_path: Path, out_dir: Path, preset: Preset = Preset.TEST, **sections) -> JobContext:
    return JobContext(
        scene_dir=input_path,
        out_dir=out_dir,
        config=resolve_config(preset, sections),
        method=Method.TWO_DGS,
        preset=preset,
        seed=0,
    )
