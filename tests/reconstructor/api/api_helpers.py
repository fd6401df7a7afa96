"""Helpers of the API tests: API keys, and uploads made on the spot (images, scene zips, videos)."""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
from PIL import Image

LOOPBACK_CLIENT = ("127.0.0.1", 50000)
ALICE_KEY = "alice-secret-key"
BOB_KEY = "bob-secret-key"


def auth(key: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {key}"}


def image_bytes(fmt: str = "PNG", size: tuple[int, int] = (32, 24), seed: int = 0) -> bytes:
    rng = np.random.default_rng(seed)
    pixels = rng.integers(0, 256, size=(size[1], size[0], 3), dtype=np.uint8)
    buf = io.BytesIO()
    Image.fromarray(pixels).save(buf, format=fmt)
    return buf.getvalue()


def zip_bytes(entries: dict[str, bytes], compression: int = zipfile.ZIP_DEFLATED) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=compression) as zf:
        for name, data in entries.items():
            zf.writestr(name, data)
    return buf.getvalue()


COLMAP_CAMERAS = "# camera list\n1 PINHOLE 32 24 30 30 16 12\n"
COLMAP_IMAGES = (
    "# image list\n"
    "1 1 0 0 0 0 0 0 1 view_000.png\n\n"
    "2 1 0 0 0 0.1 0 0 1 view_001.jpg\n\n"
)


def scene_zip(prefix: str = "room/", with_junk: bool = True) -> bytes:
    """A posed scene folder: images/, sparse/0 (text model), split.json, plus ignored files."""
    entries = {
        f"{prefix}images/view_000.png": image_bytes("PNG", seed=1),
        f"{prefix}images/view_001.jpg": image_bytes("JPEG", seed=2),
        f"{prefix}sparse/0/cameras.txt": COLMAP_CAMERAS.encode(),
        f"{prefix}sparse/0/images.txt": COLMAP_IMAGES.encode(),
        f"{prefix}sparse/0/points3D.txt": b"# no points\n",
        f"{prefix}split.json": json.dumps({"train": ["view_000.png"], "test": ["view_001.jpg"]}).encode(),
    }
    if with_junk:
        entries[f"__MACOSX/{prefix}images/._view_000.png"] = b"resource fork"
        entries[f"{prefix}notes.txt"] = b"left out of the scene"
    return zip_bytes(entries)


def video_bytes(frames: int = 4, size: tuple[int, int] = (64, 48)) -> bytes:
    import av

    buf = io.BytesIO()
    with av.open(buf, mode="w", format="mp4") as container:
        stream = container.add_stream("mpeg4", rate=4)
        stream.width, stream.height = size
        stream.pix_fmt = "yuv420p"
        rng = np.random.default_rng(0)
        for _ in range(frames):
            pixels = rng.integers(0, 256, size=(size[1], size[0], 3), dtype=np.uint8)
            for packet in stream.encode(av.VideoFrame.from_ndarray(pixels, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return buf.getvalue()


def files_field(*named: tuple[str, bytes]) -> list[tuple[str, tuple[str, bytes, str]]]:
    """The `files=` argument of an httpx multipart request."""
    return [("files", (name, data, "application/octet-stream")) for name, data in named]
