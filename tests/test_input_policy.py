"""One input policy for `g4splat run` and `POST /v1/jobs` (g4splat_shared.input_policy).

Each case of one table goes through both doors: the input reading of the ingest stage that
`g4splat run --input` uses (`resolve_input` under the ingest config's limits) and the real API
app (`POST /v1/jobs`, nothing queued). Both accept it, or both refuse it with the same code.
"""

from __future__ import annotations

import io
import json
import warnings
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient
from PIL import Image

from g4splat.api.app import create_app
from g4splat.core.errors import UserError
from g4splat.core.settings import Settings
from g4splat.ingest.config import IngestConfig
from g4splat.ingest.sources import resolve_input

# Small limits (the same on both sides) so that the limit cases stay small and fast.
LIMITS = dict(max_files=12, max_file_bytes=8 << 20, max_image_pixels=640 * 480, max_zip_ratio=200.0)
MAX_TOTAL_BYTES = 16 << 20


def image(fmt: str = "PNG", size: tuple[int, int] = (32, 24), seed: int = 0) -> bytes:
    pixels = np.random.default_rng(seed).integers(0, 256, size=(size[1], size[0], 3), dtype=np.uint8)
    buf = io.BytesIO()
    Image.fromarray(pixels).save(buf, format=fmt)
    return buf.getvalue()


def zipped(*entries: tuple[str | zipfile.ZipInfo, bytes]) -> bytes:
    """A deflated zip of (name or ZipInfo, data) entries, in order (duplicates kept)."""
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # zipfile warns on the duplicate-name case
        with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for name, data in entries:
                zf.writestr(name, data)
    return buf.getvalue()


def symlink(name: str, target: str) -> tuple[zipfile.ZipInfo, bytes]:
    info = zipfile.ZipInfo(name)
    info.external_attr = 0o120777 << 16
    return info, target.encode()


JPEG_A, JPEG_B = image("JPEG", seed=1), image("JPEG", seed=2)
PNG_A, PNG_B = image("PNG", seed=3), image("PNG", seed=4)
CAMERAS = b"# camera list\n1 PINHOLE 32 24 30 30 16 12\n"
IMAGES = b"# image list\n1 1 0 0 0 0 0 0 1 v0.png\n\n2 1 0 0 0 0.1 0 0 1 v1.jpg\n\n"
SCENE = (
    ("room/images/v0.png", PNG_A),
    ("room/images/v1.jpg", JPEG_A),
    ("room/sparse/0/cameras.txt", CAMERAS),
    ("room/sparse/0/images.txt", IMAGES),
    ("room/sparse/0/points3D.txt", b"# no points\n"),
    ("room/split.json", json.dumps({"train": ["v0.png"], "test": ["v1.jpg"]}).encode()),
)


@dataclass(frozen=True)
class Case:
    """An input given as loose files (a folder / a multi-file upload) or as one zip."""

    files: dict[str, bytes] | None = None
    zip: bytes | None = None
    refused: str | None = None  # the expected code; None: both accept


CASES: dict[str, Case] = {
    "good jpeg set": Case(files={"a.jpg": JPEG_A, "b.jpg": JPEG_B}),
    "good png set": Case(files={"a.png": PNG_A, "b.png": PNG_B}),
    "scene zip with sparse/": Case(zip=zipped(*SCENE)),
    "flat zip of images": Case(zip=zipped(("a.jpg", JPEG_A), ("b.png", PNG_A))),
    "flat zip with a text file": Case(
        zip=zipped(("a.jpg", JPEG_A), ("b.png", PNG_A), ("notes.txt", b"not a photo")), refused="unsupported_media_type"
    ),
    "__MACOSX clutter skipped": Case(
        zip=zipped(("a.jpg", JPEG_A), ("b.png", PNG_A), ("__MACOSX/._a.jpg", b"fork"), (".DS_Store", b"\0"))
    ),
    "zip with ../evil": Case(zip=zipped(("a.png", PNG_A), ("b.png", PNG_B), ("../evil.png", PNG_A)), refused="unsafe_zip_entry"),
    "zip with an absolute path": Case(zip=zipped(("a.png", PNG_A), ("/tmp/b.png", PNG_B)), refused="unsafe_zip_entry"),
    "zip with a symlink": Case(zip=zipped(("a.png", PNG_A), ("b.png", PNG_B), symlink("c.png", "/etc/passwd")), refused="unsafe_zip_entry"),
    "zip with a backslash path": Case(zip=zipped(("a.png", PNG_A), ("sub\\b.png", PNG_B)), refused="unsafe_zip_entry"),
    "zip with duplicate names": Case(zip=zipped(("a.png", PNG_A), ("b.png", PNG_B), ("a.png", PNG_B)), refused="unsafe_zip_entry"),
    "zip bomb ratio": Case(zip=zipped(("a.png", PNG_A), ("zeros.png", bytes(4 << 20))), refused="zip_bomb"),
    "zip with too many files": Case(zip=zipped(*[(f"{i}.png", image(seed=i)) for i in range(13)]), refused="too_many_files"),
    "too many photos": Case(files={f"{i}.png": image(seed=i) for i in range(13)}, refused="too_many_files"),
    "webp photo": Case(files={"a.jpg": JPEG_A, "b.webp": image("WEBP")}, refused="unsupported_media_type"),
    "bmp photo": Case(files={"a.jpg": JPEG_A, "b.bmp": image("BMP")}, refused="unsupported_media_type"),
    "tiff photo": Case(files={"a.jpg": JPEG_A, "b.tiff": image("TIFF")}, refused="unsupported_media_type"),
    "zip of webp photos": Case(zip=zipped(("a.webp", image("WEBP")), ("b.webp", image("WEBP", seed=1))), refused="unsupported_media_type"),
    "corrupt jpeg": Case(files={"a.jpg": JPEG_A, "b.jpg": JPEG_B[: len(JPEG_B) // 2]}, refused="corrupt_image"),
    "text posing as an image": Case(files={"a.jpg": JPEG_A, "b.jpg": b"just some text, not a picture"}, refused="unsupported_media_type"),
    "text in a scene's images/": Case(zip=zipped(*SCENE, ("room/images/notes.png", b"not a picture")), refused="unsupported_media_type"),
    "image above max pixels": Case(files={"a.png": PNG_A, "b.png": image(size=(700, 500))}, refused="image_too_large"),
    "empty photo file": Case(files={"a.png": PNG_A, "b.png": b""}, refused="empty_file"),
    "empty input (an empty zip)": Case(zip=zipped(), refused="no_images"),
    "zip of clutter only": Case(zip=zipped(("__MACOSX/._a.png", b"fork"), (".DS_Store", b"\0")), refused="no_images"),
    "not a zip after all": Case(zip=b"PK\x03\x04" + bytes(64), refused="corrupt_zip"),
}


@pytest.fixture
def api(tmp_path: Path, redis_url: str, monkeypatch: pytest.MonkeyPatch) -> Iterator[TestClient]:
    """The real app with the small limits; the hand-off to Celery is faked."""
    from g4splat.worker import enqueue

    monkeypatch.setattr(enqueue, "enqueue_reconstruction", lambda settings, job_id: None)
    settings = Settings(artifact_root=tmp_path / "store", redis_url=redis_url, max_total_bytes=MAX_TOTAL_BYTES, **LIMITS)
    with TestClient(create_app(settings), client=("127.0.0.1", 50000)) as client:
        yield client


def cli_verdict(case: Case, tmp: Path) -> str | None:
    """None when `g4splat run`'s input reading accepts the case, else the refusal's code."""
    if case.zip is not None:
        source = tmp / "input.zip"
        source.write_bytes(case.zip)
    else:
        source = tmp / "photos"
        source.mkdir()
        for name, data in (case.files or {}).items():
            (source / name).write_bytes(data)
    limits = IngestConfig(max_unpacked_bytes=MAX_TOTAL_BYTES, **LIMITS).input_limits()
    try:
        resolve_input(source, tmp / "unpacked", limits)
    except UserError as exc:
        return exc.code
    return None


def api_verdict(case: Case, client: TestClient) -> str | None:
    """None when POST /v1/jobs accepts the case (201), else the error code it answers."""
    named = [("input.zip", case.zip)] if case.zip is not None else list((case.files or {}).items())
    resp = client.post("/v1/jobs", files=[("files", (n, d, "application/octet-stream")) for n, d in named])
    if resp.status_code == 201:
        return None
    assert 400 <= resp.status_code < 500, resp.text
    return resp.json()["error"]["code"]


@pytest.mark.parametrize("case", list(CASES.values()), ids=list(CASES))
def test_the_cli_and_the_api_agree(case: Case, api: TestClient, tmp_path: Path) -> None:
    cli, served = cli_verdict(case, tmp_path), api_verdict(case, api)
    assert (cli, served) == (case.refused, case.refused)

