"""POST /v1/jobs refusals: each is a 4xx with an error code and leaves nothing behind."""

from __future__ import annotations

import io
import json
import zipfile

import pytest
from api_helpers import files_field, image_bytes, scene_zip, zip_bytes
from fastapi.testclient import TestClient
from g4splat_shared.artifact_store import JobStore


def _symlink_zip() -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("images/a.png", image_bytes())
        link = zipfile.ZipInfo("images/b.png")
        link.external_attr = (0o120777 << 16)
        zf.writestr(link, "/etc/passwd")
    return buf.getvalue()


def _truncated_jpeg() -> bytes:
    data = image_bytes("JPEG", size=(64, 64))
    return data[: len(data) // 2]


def _bomb_zip() -> bytes:
    return zip_bytes({"images/a.png": image_bytes(), "images/zeros.png": bytes(4 << 20)})


NOT_A_VIDEO = b"\x00\x00\x00\x18ftypisom\x00\x00\x02\x00isomiso2" + bytes(range(256)) * 8

REFUSALS = {
    "no files": (dict(data={"method": "2dgs"}), 422, "invalid_request"),
    "empty file": (dict(files=files_field(("a.png", b""))), 400, "empty_file"),
    "text named .jpg": (dict(files=files_field(("a.jpg", b"just some text, not a picture"))), 415, "unsupported_media_type"),
    "corrupt png": (dict(files=files_field(("a.png", b"\x89PNG\r\n\x1a\n" + b"garbage" * 20))), 422, "corrupt_image"),
    "truncated jpeg": (dict(files=files_field(("a.jpg", _truncated_jpeg()))), 422, "corrupt_image"),
    "too many pixels": (dict(files=files_field(("a.png", image_bytes(size=(700, 500))))), 413, "image_too_large"),
    "too many files": (dict(files=files_field(*[(f"{i}.png", image_bytes(seed=i)) for i in range(13)])), 413, "too_many_files"),
    "image and zip": (dict(files=files_field(("a.png", image_bytes()), ("s.zip", scene_zip()))), 422, "mixed_upload"),
    "zip with ../": (dict(files=files_field(("s.zip", zip_bytes({"images/a.png": image_bytes(), "../evil.png": image_bytes()})))), 422, "unsafe_zip_entry"),
    "zip with absolute path": (dict(files=files_field(("s.zip", zip_bytes({"/tmp/a.png": image_bytes()})))), 422, "unsafe_zip_entry"),
    "zip with symlink": (dict(files=files_field(("s.zip", _symlink_zip()))), 422, "unsafe_zip_entry"),
    "zip bomb ratio": (dict(files=files_field(("s.zip", _bomb_zip()))), 413, "zip_bomb"),
    "zip entry too large": (dict(files=files_field(("s.zip", zip_bytes({"images/a.png": bytes(9 << 20)}, zipfile.ZIP_STORED)))), 413, "file_too_large"),
    "zip with a text image": (dict(files=files_field(("s.zip", zip_bytes({"scene/images/a.png": b"not an image"})))), 415, "unsupported_media_type"),
    "zip without images": (dict(files=files_field(("s.zip", zip_bytes({"scene/images/": b"", "scene/split.json": b"{}"})))), 422, "no_images"),
    "zip with bad split.json": (dict(files=files_field(("s.zip", zip_bytes({"images/a.png": image_bytes(), "split.json": b"{nope"})))), 422, "invalid_scene_file"),
    "not a zip after all": (dict(files=files_field(("s.zip", b"PK\x03\x04" + b"\x00" * 64))), 422, "corrupt_zip"),
    "video without frames": (dict(files=files_field(("v.mp4", NOT_A_VIDEO))), 422, "undecodable_video"),
    "unknown method": (dict(files=files_field(("a.png", image_bytes()), ("b.png", image_bytes(seed=1))), data={"method": "nerf"}), 422, "invalid_request"),
    "unknown preset": (dict(files=files_field(("a.png", image_bytes()), ("b.png", image_bytes(seed=1))), data={"preset": "huge"}), 422, "invalid_request"),
    "negative views": (dict(files=files_field(("a.png", image_bytes()), ("b.png", image_bytes(seed=1))), data={"views": "0"}), 422, "invalid_request"),
    "unknown method in json": (dict(files=files_field(("a.png", image_bytes()), ("b.png", image_bytes(seed=1))), data={"options": json.dumps({"method": "nerf"})}), 422, "invalid_options"),
    "unknown option in json": (dict(files=files_field(("a.png", image_bytes()), ("b.png", image_bytes(seed=1))), data={"options": json.dumps({"metod": "2dgs"})}), 422, "unknown_field"),
    "options not json": (dict(files=files_field(("a.png", image_bytes()), ("b.png", image_bytes(seed=1))), data={"options": "{method: 2dgs"}), 422, "invalid_options"),
    "options and fields": (dict(files=files_field(("a.png", image_bytes()), ("b.png", image_bytes(seed=1))), data={"options": "{}", "seed": "3"}), 422, "conflicting_options"),
    "one photo without a diffusion inpainter": (dict(files=files_field(("a.png", image_bytes()))), 422, "single_view_needs_diffusion"),
    "one photo in a zip with the opencv inpainter": (dict(files=files_field(("s.zip", zip_bytes({"a.png": image_bytes()}))), data={"inpainter": "opencv"}), 422, "single_view_needs_diffusion"),
    "unknown form field": (dict(files=files_field(("a.png", image_bytes()), ("b.png", image_bytes(seed=1))), data={"metod": "2dgs"}), 422, "unknown_field"),
}


def _assert_nothing_left(store: JobStore, enqueued: list[str]) -> None:
    assert list(store.jobs_dir.iterdir()) == []
    assert list(store.staging_dir.iterdir()) == []
    assert enqueued == []


@pytest.mark.parametrize("request_kwargs,status,code", list(REFUSALS.values()), ids=list(REFUSALS))
def test_refused_upload(client: TestClient, store: JobStore, enqueued, request_kwargs, status, code):
    resp = client.post("/v1/jobs", **request_kwargs)
    assert resp.status_code == status, resp.text
    body = resp.json()
    assert body["error"]["code"] == code and body["error"]["message"]
    _assert_nothing_left(store, enqueued)


def test_huge_declared_content_length_is_refused_before_reading(client: TestClient, store: JobStore, enqueued):
    resp = client.post(
        "/v1/jobs",
        content=b"--x--\r\n",
        headers={"Content-Type": "multipart/form-data; boundary=x", "Content-Length": str(1 << 40)},
    )
    assert resp.status_code == 413
    assert resp.json()["error"]["code"] == "upload_too_large"
    _assert_nothing_left(store, enqueued)


def test_streamed_body_over_the_limit_is_refused(client: TestClient, store: JobStore, enqueued, settings):
    boundary = "b0undary"
    head = (f"--{boundary}\r\nContent-Disposition: form-data; name=\"files\"; filename=\"a.png\"\r\n"
            "Content-Type: image/png\r\n\r\n").encode()
    chunk = bytes(1 << 20)

    def body():
        yield head
        for _ in range(settings.max_total_bytes // len(chunk) + 4):
            yield chunk

    resp = client.post("/v1/jobs", content=body(), headers={"Content-Type": f"multipart/form-data; boundary={boundary}"})
    assert resp.status_code == 413
    assert resp.json()["error"]["code"] == "upload_too_large"
    _assert_nothing_left(store, enqueued)


def test_total_size_over_the_limit(make_settings, enqueued):
    from api_helpers import LOOPBACK_CLIENT

    from g4splat.api.app import create_app

    settings = make_settings(max_total_bytes=3000)
    with TestClient(create_app(settings), client=LOOPBACK_CLIENT) as client:
        files = files_field(*[(f"{i}.png", image_bytes(size=(32, 24), seed=i)) for i in range(3)])
        resp = client.post("/v1/jobs", files=files)
    assert resp.status_code == 413 and resp.json()["error"]["code"] == "upload_too_large"
    _assert_nothing_left(JobStore(settings.artifact_root), enqueued)


def test_errors_of_the_framework_have_the_same_shape(client: TestClient):
    resp = client.get("/v1/nothing-here")
    assert resp.status_code == 404 and resp.json()["error"]["code"] == "not_found"
    resp = client.put("/v1/jobs")
    assert resp.status_code == 405 and resp.json()["error"]["code"] == "method_not_allowed"
    resp = client.get("/v1/jobs", params={"limit": "0"})
    assert resp.status_code == 422 and resp.json()["error"]["code"] == "invalid_request"
