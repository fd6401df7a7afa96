"""A scene zip over HTTP to downloadable meshes, through Redis and real Celery workers."""

from __future__ import annotations

import hashlib

import pytest
from mesh_files import glb_counts, ply_counts
from service_client import EventFollower, download, submit, wait_final

pytestmark = pytest.mark.integration


def test_a_scene_zip_becomes_downloadable_meshes(service_processes, scene_zip, tmp_path):
    service = service_processes
    service.start_redis()
    service.start_api()
    service.start_inpaint_worker()
    service.start_reconstruct_worker()

    job = submit(service.api_url, scene_zip)
    follower = EventFollower(service.api_url, job["id"])
    job = wait_final(service.api_url, job["id"], timeout_s=120)
    assert job["status"] == "succeeded", job
    assert job["progress"] == 1.0 and job["attempts"] == 1
    ran = [timing for timing in job["stages"] if timing["seconds"] is not None]
    assert ran and all(timing["threads"] == 1 for timing in ran), job["stages"]

    glb = download(service.api_url, job, "mesh.glb")
    ply = download(service.api_url, job, "mesh.ply")
    for name, data in (("mesh.glb", glb), ("mesh.ply", ply)):
        listed = next(a for a in job["artifacts"] if a["name"] == name)
        assert listed["size"] == len(data) and listed["sha256"] == hashlib.sha256(data).hexdigest()
    glb_mesh, ply_mesh = glb_counts(glb), ply_counts(ply)
    assert glb_mesh.vertices > 0 and glb_mesh.faces > 0
    assert ply_mesh.vertices > 0 and ply_mesh.faces > 0

    import open3d as o3d

    (tmp_path / "mesh.ply").write_bytes(ply)
    mesh = o3d.io.read_triangle_mesh(str(tmp_path / "mesh.ply"))
    assert len(mesh.vertices) == ply_mesh.vertices and len(mesh.triangles) == ply_mesh.faces

    follower.join()
    stages = [timing["name"] for timing in job["stages"]]
    expected = [(kind, name) for name in stages for kind in ("stage_started", "stage_finished")]
    assert follower.stage_sequence() == expected
    statuses = [data["status"] for kind, data in follower.events if kind == "status"]
    assert statuses[-1] == "succeeded" and "running" in statuses
