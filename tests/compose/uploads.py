"""The three kinds of upload a user sends, made from one tiny procedural room."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

VIEWS, WIDTH, HEIGHT = 20, 160, 120
# The video's frames: the test preset keeps 8 keyframes, and SfM poses 8 frames of this room
# only at this size.
VIDEO_VIEWS, VIDEO_WIDTH, VIDEO_HEIGHT = 24, 320, 240


@dataclass(frozen=True)
class Uploads:
    scene_zip: Path  # images/, sparse/0 and split.json: posed, no SfM needed
    photos: list[Path]  # the same images alone: posed by SfM
    video: Path  # a walk through the same room, as an mp4


def _synth(scene: Path, views: int, width: int, height: int) -> None:
    cmd = [str(Path(sys.executable).parent / "g4splat"), "scene", "synth", "--out", str(scene),
           "--views", str(views), "--width", str(width), "--height", str(height)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    if done.returncode != 0:
        raise RuntimeError(f"`{' '.join(cmd)}` failed:\n{done.stderr}")


def _video(frames: list[Path], out: Path, fps: int = 4) -> None:
    import av

    with av.open(str(out), mode="w", format="mp4") as container:
        stream = container.add_stream("mpeg4", rate=fps)
        stream.width, stream.height = Image.open(frames[0]).size
        stream.pix_fmt = "yuv420p"
        stream.bit_rate = 4_000_000
        for path in frames:
            pixels = np.asarray(Image.open(path).convert("RGB"))
            for packet in stream.encode(av.VideoFrame.from_ndarray(pixels, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)


def make_uploads(root: Path) -> Uploads:
    scene = root / "scene"
    _synth(scene, VIEWS, WIDTH, HEIGHT)
    archive = root / "scene.zip"
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as zf:
        for path in sorted(scene.rglob("*")):
            rel = path.relative_to(scene)
            if path.is_file() and rel.parts[0] in ("images", "sparse", "split.json"):
                zf.write(path, rel.as_posix())
    photos = sorted((scene / "images").iterdir())
    filmed = root / "filmed"
    _synth(filmed, VIDEO_VIEWS, VIDEO_WIDTH, VIDEO_HEIGHT)
    video = root / "walkthrough.mp4"
    _video(sorted((filmed / "images").iterdir()), video)
    return Uploads(scene_zip=archive, photos=photos, video=video)
