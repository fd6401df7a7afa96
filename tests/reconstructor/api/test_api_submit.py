"""POST /v1/jobs: accepted uploads, options and idempotency."""

from __future__ import annotations

import json

from api_helpers import ALICE_KEY, BOB_KEY, auth, files_field, image_bytes, scene_zip, video_bytes, zip_bytes
from fastapi.testclient import TestClient
from g4splat_shared.artifact_store import JobStore
from g4splat_shared.enums import InpainterBackend, Method, Preset
from g4splat_shared.jobs import InputKind, JobRecord, JobStatus
from PIL import Image


def test_images_upload_creates_a_queued_job_and_enqueues_it_once(client: TestClient, store: JobStore, enqueued, settings):
    files = files_field(("a.png", image_bytes("PNG", seed=1)), ("b.jpeg", image_bytes("JPEG", seed=2)), ("c.png", image_bytes("PNG", seed=3)))
    resp = client.post("/v1/jobs", files=files, data={"method": "2dgs", "preset": "test", "views": "3", "seed": "7"})
    assert resp.status_code == 201, resp.text
    job = resp.json()
    assert resp.headers["Location"] == f"/v1/jobs/{job['id']}"
    assert job["status"] == "queued" and job["method"] == "2dgs" and job["preset"] == "test"
    assert job["views"] == 3 and job["seed"] == 7 and job["progress"] == 0.0
    assert job["input"] == {"kind": "scene", "files": 3, "images": 3, "bytes": job["input"]["bytes"], "posed": False}
    assert enqueued == [job["id"]]

    record = JobRecord.model_validate_json(store.record_path(job["id"]).read_text())
    assert record.owner == "local" and record.status is JobStatus.QUEUED
    assert (record.method, record.preset, record.seed, record.views) == (Method.TWO_DGS, Preset.TEST, 7, 3)
    images = sorted(p.name for p in (store.input_dir(job["id"]) / "images").iterdir())
    assert images == ["a.png", "b.jpg", "c.png"]
    assert record.input.bytes == sum(p.stat().st_size for p in (store.input_dir(job["id"]) / "images").iterdir())
    assert list(store.staging_dir.iterdir()) == []


def test_defaults_come_from_settings(client: TestClient, settings):
    resp = client.post("/v1/jobs", files=files_field(("a.png", image_bytes()), ("b.png", image_bytes(seed=1))))
    assert resp.status_code == 201
    job = resp.json()
    assert job["method"] == settings.default_method.value and job["preset"] == settings.default_preset.value
    assert job["seed"] == 0 and job["views"] is None and job["inpainter"] is None


def test_image_types_come_from_content_not_names(client: TestClient, store: JobStore):
    files = files_field(("photo.jpg", image_bytes("PNG")), ("../../evil name.png", image_bytes("JPEG")), ("photo.png", image_bytes("PNG", seed=5)))
    job = client.post("/v1/jobs", files=files).json()
    names = sorted(p.name for p in (store.input_dir(job["id"]) / "images").iterdir())
    assert names == ["evil_name.jpg", "photo.png", "photo_2.png"]
    for name in names:
        with Image.open(store.input_dir(job["id"]) / "images" / name) as im:
            assert im.format == {"jpg": "JPEG", "png": "PNG"}[name.rsplit(".", 1)[1]]


def test_scene_zip_keeps_the_scene_layout(client: TestClient, store: JobStore, enqueued):
    resp = client.post("/v1/jobs", files=files_field(("scene.zip", scene_zip())), data={"method": "2dgs"})
    assert resp.status_code == 201, resp.text
    job = resp.json()
    assert job["input"]["kind"] == "scene" and job["input"]["images"] == 2 and job["input"]["posed"] is True
    root = store.input_dir(job["id"])
    stored = sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())
    assert stored == [
        "images/view_000.png",
        "images/view_001.jpg",
        "sparse/0/cameras.txt",
        "sparse/0/images.txt",
        "sparse/0/points3D.txt",
        "split.json",
    ]
    assert json.loads((root / "split.json").read_text())["test"] == ["view_001.jpg"]
    assert enqueued == [job["id"]]
    assert store.input_path(store.require(job["id"])) == root


def test_flat_zip_of_images(client: TestClient, store: JobStore):
    data = zip_bytes({"a.png": image_bytes(seed=1), "sub/b.jpg": image_bytes("JPEG", seed=2), ".DS_Store": b"junk"})
    job = client.post("/v1/jobs", files=files_field(("pics.zip", data))).json()
    assert job["input"]["images"] == 2 and job["input"]["posed"] is False
    assert sorted(p.name for p in (store.input_dir(job["id"]) / "images").iterdir()) == ["a.png", "b.jpg"]


def test_video_upload(client: TestClient, store: JobStore):
    resp = client.post("/v1/jobs", files=files_field(("clip.bin", video_bytes())))
    assert resp.status_code == 201, resp.text
    job = resp.json()
    assert job["input"]["kind"] == "video" and job["input"]["images"] == 0
    record = store.require(job["id"])
    assert record.input.kind is InputKind.VIDEO
    assert store.input_path(record) == store.input_dir(job["id"]) / "video.mp4"
    assert store.input_path(record).stat().st_size == record.input.bytes


def test_options_as_one_json_field(client: TestClient):
    options = json.dumps({"method": "g4splat", "preset": "cpu", "inpainter": "opencv", "seed": 11, "views": 5})
    job = client.post("/v1/jobs", files=files_field(("a.png", image_bytes()), ("b.png", image_bytes(seed=1))), data={"options": options}).json()
    assert (job["method"], job["preset"], job["inpainter"], job["seed"], job["views"]) == (
        Method.G4SPLAT.value,
        Preset.CPU.value,
        InpainterBackend.OPENCV.value,
        11,
        5,
    )


def test_idempotency_key_returns_the_same_job(client: TestClient, store: JobStore, enqueued):
    files = files_field(("a.png", image_bytes()), ("b.png", image_bytes(seed=1)))
    first = client.post("/v1/jobs", files=files, headers={"Idempotency-Key": "upload-1"})
    second = client.post("/v1/jobs", files=files_field(("b.png", image_bytes(seed=4))), headers={"Idempotency-Key": "upload-1"})
    assert first.status_code == 201 and second.status_code == 200
    assert second.json()["id"] == first.json()["id"]
    assert second.headers["Location"] == first.headers["Location"]
    assert enqueued == [first.json()["id"]]
    assert len(store.ids()) == 1
    assert list(store.staging_dir.iterdir()) == []
    other = client.post("/v1/jobs", files=files, headers={"Idempotency-Key": "upload-2"})
    assert other.status_code == 201 and other.json()["id"] != first.json()["id"]


def test_idempotency_is_per_owner(keyed_client: TestClient, enqueued):
    files = files_field(("a.png", image_bytes()), ("b.png", image_bytes(seed=1)))
    a = keyed_client.post("/v1/jobs", files=files, headers={**auth(ALICE_KEY), "Idempotency-Key": "same"})
    b = keyed_client.post("/v1/jobs", files=files, headers={**auth(BOB_KEY), "Idempotency-Key": "same"})
    assert a.status_code == b.status_code == 201
    assert a.json()["id"] != b.json()["id"]
    assert len(enqueued) == 2


def test_a_broker_failure_still_records_the_job(client: TestClient, store: JobStore, monkeypatch):
    from g4splat.worker import enqueue

    def broken(settings, job_id):
        raise ConnectionError("broker down")

    monkeypatch.setattr(enqueue, "enqueue_reconstruction", broken)
    resp = client.post("/v1/jobs", files=files_field(("a.png", image_bytes()), ("b.png", image_bytes(seed=1))))
    assert resp.status_code == 201
    assert store.require(resp.json()["id"]).status is JobStatus.QUEUED


def test_one_photo_with_a_single_view_backend_is_accepted(client: TestClient, store: JobStore, enqueued):
    resp = client.post("/v1/jobs", files=files_field(("room.png", image_bytes())), data={"inpainter": "seva"})
    assert resp.status_code == 201, resp.text
    job = resp.json()
    assert job["inpainter"] == "seva" and enqueued == [job["id"]]
    assert [p.name for p in (store.input_dir(job["id"]) / "images").iterdir()] == ["room.png"]
