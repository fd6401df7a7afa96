"""GET /v1/jobs/{id}/artifacts/{name}: ETag, Range, If-None-Match, archives."""

from __future__ import annotations

import hashlib
import io
import zipfile

import numpy as np
import pytest
from api_helpers import files_field, image_bytes
from fastapi.testclient import TestClient
from g4splat_shared.artifact_store import JobStore, describe_artifacts
from g4splat_shared.jobs import JobStatus


@pytest.fixture
def finished_job(client: TestClient, store: JobStore) -> tuple[str, bytes]:
    job_id = client.post("/v1/jobs", files=files_field(("a.png", image_bytes()), ("b.png", image_bytes(seed=1)))).json()["id"]
    out = store.out_dir(job_id)
    (out / "renders" / "test").mkdir(parents=True)
    mesh = np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8).tobytes()
    (out / "mesh.ply").write_bytes(mesh)
    (out / "renders" / "test" / "v0.png").write_bytes(image_bytes(seed=9))
    store.update(job_id, lambda r: r.evolve(status=JobStatus.SUCCEEDED, progress=1.0, artifacts=describe_artifacts(out)))
    return job_id, mesh


def test_full_download_has_etag_and_length(client: TestClient, finished_job):
    job_id, mesh = finished_job
    resp = client.get(f"/v1/jobs/{job_id}/artifacts/mesh.ply")
    assert resp.status_code == 200 and resp.content == mesh
    assert resp.headers["ETag"] == f'"{hashlib.sha256(mesh).hexdigest()}"'
    assert int(resp.headers["Content-Length"]) == len(mesh)
    assert resp.headers["Accept-Ranges"] == "bytes"
    listed = client.get(f"/v1/jobs/{job_id}").json()["artifacts"]
    assert {"name": "mesh.ply", "size": len(mesh), "sha256": hashlib.sha256(mesh).hexdigest(), "url": f"/v1/jobs/{job_id}/artifacts/mesh.ply"} in listed


def test_byte_ranges(client: TestClient, finished_job):
    job_id, mesh = finished_job
    url = f"/v1/jobs/{job_id}/artifacts/mesh.ply"
    part = client.get(url, headers={"Range": "bytes=100-199"})
    assert part.status_code == 206 and part.content == mesh[100:200]
    assert part.headers["Content-Range"] == f"bytes 100-199/{len(mesh)}"
    assert int(part.headers["Content-Length"]) == 100
    tail = client.get(url, headers={"Range": "bytes=-10"})
    assert tail.status_code == 206 and tail.content == mesh[-10:]
    open_ended = client.get(url, headers={"Range": f"bytes={len(mesh) - 3}-"})
    assert open_ended.content == mesh[-3:]
    outside = client.get(url, headers={"Range": f"bytes={len(mesh) + 10}-{len(mesh) + 20}"})
    assert outside.status_code == 416
    assert outside.headers["Content-Range"] == f"bytes */{len(mesh)}"


def test_if_none_match(client: TestClient, finished_job):
    job_id, mesh = finished_job
    url = f"/v1/jobs/{job_id}/artifacts/mesh.ply"
    etag = client.get(url).headers["ETag"]
    cached = client.get(url, headers={"If-None-Match": etag})
    assert cached.status_code == 304 and cached.content == b"" and cached.headers["ETag"] == etag
    stale = client.get(url, headers={"If-None-Match": '"0000"'})
    assert stale.status_code == 200 and stale.content == mesh


def test_archive_is_built_on_demand_and_stable(client: TestClient, finished_job, store: JobStore):
    job_id, _ = finished_job
    url = f"/v1/jobs/{job_id}/artifacts/renders.zip"
    first = client.get(url)
    assert first.status_code == 200 and first.headers["Content-Type"] == "application/zip"
    with zipfile.ZipFile(io.BytesIO(first.content)) as zf:
        assert zf.namelist() == ["test/v0.png"]
    assert first.headers["ETag"] == f'"{hashlib.sha256(first.content).hexdigest()}"'
    second = client.get(url)
    assert second.content == first.content and second.headers["ETag"] == first.headers["ETag"]
    assert client.get(url, headers={"If-None-Match": first.headers["ETag"]}).status_code == 304


def test_missing_artifacts_are_404(client: TestClient, finished_job):
    job_id, _ = finished_job
    for name in ("mesh.glb", "cameras.zip", "record.json", "..%2Frecord.json"):
        resp = client.get(f"/v1/jobs/{job_id}/artifacts/{name}")
        assert resp.status_code == 404, name
        assert resp.json()["error"]["code"] in ("artifact_not_found", "not_found")


def test_every_served_content_type_is_documented(client: TestClient, finished_job, store: JobStore):
    """What a download's Content-Type says is among the schema's 200 content types (schemathesis'
    ST105 found a glb served as model/gltf-binary where only octet-stream was documented)."""
    job_id, _ = finished_job
    out = store.out_dir(job_id)
    for name in ("mesh.glb", "mesh.obj", "metrics.json"):
        (out / name).write_bytes(b"{}")
    store.update(job_id, lambda r: r.evolve(artifacts=describe_artifacts(out)))
    operation = client.get("/openapi.json").json()["paths"]["/v1/jobs/{job_id}/artifacts/{name}"]["get"]
    documented = set(operation["responses"]["200"]["content"])
    served = set()
    for name in ("mesh.glb", "mesh.obj", "metrics.json", "mesh.ply", "renders.zip"):
        resp = client.get(f"/v1/jobs/{job_id}/artifacts/{name}")
        assert resp.status_code == 200, (name, resp.text)
        served.add(resp.headers["Content-Type"].split(";")[0])
    assert served == {"model/gltf-binary", "model/obj", "application/json", "application/octet-stream", "application/zip"}
    assert served <= documented, served - documented
