"""The web app's read-only routes: /v1/options, a job's views, loops and images, and / itself."""

from __future__ import annotations

import json

import numpy as np
import pytest
from api_helpers import ALICE_KEY, BOB_KEY, auth, files_field, image_bytes
from fastapi.testclient import TestClient
from g4splat_shared.artifact_store import JobStore, describe_artifacts
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at
from g4splat_shared.jobs import JobStatus

from g4splat.api.routes.web import WEB_DIR
from g4splat.export.cameras import GeneratedFrame, write_cameras


def _camera(name: str, eye: tuple[float, float, float]) -> Camera:
    w2c = look_at(np.array(eye), np.zeros(3), np.array([0.0, 0.0, 1.0]))
    return Camera(K=intrinsics_from_fov(32, 24, 60.0), width=32, height=24, world_to_camera=w2c, name=name)


@pytest.fixture
def finished_job(client: TestClient, store: JobStore, tmp_path) -> str:
    """A job whose folder holds what a g4splat run leaves: cameras, renders, a loop report."""
    files = files_field(("view_a.png", image_bytes(seed=1)), ("view_b.png", image_bytes(seed=2)),
                        ("view_t.png", image_bytes(seed=3)))
    job_id = client.post("/v1/jobs", files=files).json()["id"]
    out = store.out_dir(job_id)
    generated_image = tmp_path / "g.png"
    generated_image.write_bytes(image_bytes(seed=4))
    write_cameras(
        out / "cameras",
        [_camera("view_a.png", (2.0, 0.0, 1.0)), _camera("view_b.png", (0.0, 2.0, 1.0))],
        generated=[GeneratedFrame(_camera("loop1_000.png", (-2.0, 0.0, 1.0)), generated_image)],
    )
    (out / "renders" / "test").mkdir(parents=True)
    (out / "renders" / "test" / "view_t.png").write_bytes(image_bytes(seed=5))
    (out / "renders" / "mesh_preview.png").write_bytes(image_bytes(seed=6))
    (out / "report" / "loop1").mkdir(parents=True)
    for kind in ("render", "mask", "completed", "image"):
        (out / "report" / "loop1" / f"loop1_000.{kind}.png").write_bytes(image_bytes(seed=7))
    (out / "report.html").write_text("<html></html>")
    manifest = {"stages": [{"name": "train", "status": "done", "seconds": 3.0, "summary": {}},
                           {"name": "loop1", "status": "done", "seconds": 2.5, "summary": {"views": 1, "inpainter": "mock"}}]}
    (out / "manifest.json").write_text(json.dumps(manifest))
    store.update(job_id, lambda r: r.evolve(status=JobStatus.SUCCEEDED, progress=1.0, artifacts=describe_artifacts(out)))
    return job_id


def test_views_list_training_and_generated_cameras_with_their_images(client: TestClient, finished_job: str):
    views = client.get(f"/v1/jobs/{finished_job}/views").json()
    cameras = views["cameras"]
    assert [(c["kind"], c["name"]) for c in cameras] == [
        ("train", "view_a.png"), ("train", "view_b.png"), ("generated", "loop1_000.png")
    ]
    first = cameras[0]
    expected = look_at(np.array([2.0, 0.0, 1.0]), np.zeros(3), np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(np.array(first["world_to_camera"]), expected, atol=1e-9)
    np.testing.assert_allclose(np.array(first["K"]), intrinsics_from_fov(32, 24, 60.0), atol=1e-9)
    assert (first["width"], first["height"]) == (32, 24)
    photo = client.get(first["image_url"])
    assert photo.status_code == 200 and photo.headers["content-type"] == "image/png"
    assert photo.content == image_bytes(seed=1)
    assert client.get(cameras[2]["image_url"]).content == image_bytes(seed=4)
    assert views["test"] == [{
        "name": "view_t",
        "render_url": f"/v1/jobs/{finished_job}/images/test_renders/view_t.png",
        "photo_url": f"/v1/jobs/{finished_job}/images/photos/view_t.png",
    }]
    assert client.get(views["test"][0]["render_url"]).content == image_bytes(seed=5)
    assert [r["name"] for r in views["renders"]] == ["mesh_preview.png"]


def test_views_of_a_job_that_has_not_exported_are_empty(client: TestClient):
    job_id = client.post("/v1/jobs", files=files_field(("a.png", image_bytes()), ("b.png", image_bytes(seed=1)))).json()["id"]
    assert client.get(f"/v1/jobs/{job_id}/views").json() == {"cameras": [], "test": [], "renders": []}
    assert client.get(f"/v1/jobs/{job_id}/loops").json() == {"data": [], "report_url": None}


def test_loops_report_the_manifest_figures_and_pictures(client: TestClient, finished_job: str):
    loops = client.get(f"/v1/jobs/{finished_job}/loops").json()
    assert loops["report_url"] == f"/v1/jobs/{finished_job}/artifacts/report.html"
    [loop] = loops["data"]
    assert (loop["loop"], loop["status"], loop["seconds"]) == (1, "done", 2.5)
    assert loop["summary"] == {"views": 1, "inpainter": "mock"}
    [view] = loop["views"]
    assert view["name"] == "loop1_000" and set(view["pictures"]) == {"render", "mask", "completed", "image"}
    assert client.get(view["pictures"]["mask"]).status_code == 200


@pytest.mark.parametrize(
    "path",
    ["photos/..%2F..%2Frecord.json", "photos/record.json", "nowhere/view_a.png", "photos/missing.png",
     "loop0/loop1_000.mask.png", "test_renders/.hidden.png"],
)
def test_images_outside_the_listed_folders_are_not_found(client: TestClient, finished_job: str, path: str):
    resp = client.get(f"/v1/jobs/{finished_job}/images/{path}")
    assert resp.status_code == 404
    assert resp.json()["error"]["code"] in ("image_not_found", "not_found")


def test_another_owners_views_do_not_exist(keyed_client: TestClient):
    job_id = keyed_client.post("/v1/jobs", files=files_field(("a.png", image_bytes()), ("b.png", image_bytes(seed=1))), headers=auth(ALICE_KEY)).json()["id"]
    for path in ("views", "loops", "images/photos/a.png"):
        assert keyed_client.get(f"/v1/jobs/{job_id}/{path}", headers=auth(ALICE_KEY)).status_code == 200
        resp = keyed_client.get(f"/v1/jobs/{job_id}/{path}", headers=auth(BOB_KEY))
        assert resp.status_code == 404 and resp.json()["error"]["code"] == "job_not_found"
        assert keyed_client.get(f"/v1/jobs/{job_id}/{path}").status_code == 401


def test_options_show_the_servers_defaults_without_a_key(keyed_client: TestClient, keyed_settings):
    options = keyed_client.get("/v1/options").json()
    assert options["default_method"] == keyed_settings.default_method.value
    assert options["default_preset"] == keyed_settings.default_preset.value
    assert options["default_inpainter"] in options["inpainters"]
    assert options["api_keys_required"] is True
    assert options["limits"]["max_files"] == keyed_settings.max_files


def test_the_web_app_is_served_at_the_root(client: TestClient):
    page = client.get("/")
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assets = [a for a in page.text.split('"') if a.startswith("/assets/")]
    assert len(assets) == 2, assets
    for asset in assets:
        resp = client.get(asset)
        assert resp.status_code == 200 and len(resp.content) > 1000
        assert (WEB_DIR / asset.lstrip("/")).read_bytes() == resp.content
    assert "cdn" not in page.text.lower() and "http" not in page.text.replace("http-equiv", "")
    missing = client.get("/v1/no-such-route")
    assert missing.status_code == 404 and missing.json()["error"]["code"] == "not_found"


def test_photos_of_a_video_job_come_from_the_ingested_frames(client: TestClient, store: JobStore):
    job_id = client.post("/v1/jobs", files=files_field(("a.png", image_bytes()), ("b.png", image_bytes(seed=1)))).json()["id"]
    frames = store.out_dir(job_id) / "work" / "ingest" / "scene" / "images"
    frames.mkdir(parents=True)
    (frames / "frame_0003.png").write_bytes(image_bytes(seed=8))
    write_cameras(store.out_dir(job_id) / "cameras", [_camera("frame_0003.png", (2.0, 0.0, 1.0))])
    [view] = client.get(f"/v1/jobs/{job_id}/views").json()["cameras"]
    assert client.get(view["image_url"]).content == image_bytes(seed=8)
