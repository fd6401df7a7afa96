"""The filesystem job store: records, locking, archives."""

from __future__ import annotations

import multiprocessing
import zipfile
from pathlib import Path

import pytest
from g4splat_shared.artifact_store import (
    ARTIFACT_FILES,
    JobNotFound,
    JobStore,
    describe_artifacts,
    file_sha256,
)
from g4splat_shared.jobs import ArtifactRef, JobRecord, job_id_for, new_job_id
from job_store_factories import FakeClock, create_job, make_record


def test_create_publishes_record_and_input_together(store: JobStore):
    record = make_record()
    staging = store.new_staging()
    (staging / "input").mkdir()
    (staging / "input" / "x.txt").write_text("hi")
    result = store.create(record, staging)
    assert result.created and result.record == record
    assert not staging.exists()
    assert store.get(record.id) == record
    assert (store.input_path(record) / "x.txt").read_text() == "hi"
    assert JobRecord.model_validate_json(store.record_path(record.id).read_text()) == record


def test_create_with_an_existing_id_returns_the_first_job_and_drops_the_second_upload(store: JobStore):
    first = create_job(store, make_record(job_id=job_id_for("alice", "k"), idempotency_key="k"))
    staging = store.new_staging()
    (staging / "input").mkdir()
    again = store.create(make_record(job_id=first.id, seed=9, idempotency_key="k"), staging)
    assert not again.created and again.record == first
    assert not staging.exists()
    assert store.find_idempotent("alice", "k") == first
    assert store.find_idempotent("bob", "k") is None


def test_create_replaces_a_folder_left_without_a_record(store: JobStore):
    record = make_record()
    (store.jobs_dir / record.id / "out").mkdir(parents=True)
    assert create_job(store, record) == record
    assert store.get(record.id) == record
    assert not (store.jobs_dir / record.id / "out").exists()


def test_get_of_unknown_or_malformed_ids(store: JobStore):
    assert store.get(new_job_id()) is None
    assert store.get("../../etc/passwd") is None
    with pytest.raises(JobNotFound):
        store.require(new_job_id())
    with pytest.raises(JobNotFound):
        store.update("../x", lambda r: r)


def test_list_is_per_owner_newest_first_and_paginated(store: JobStore, clock: FakeClock):
    created = []
    for i in range(7):
        clock.advance(1)
        created.append(create_job(store, make_record(owner="alice", created_at=clock(), seed=i)))
        create_job(store, make_record(owner="bob", created_at=clock()))
    newest_first = [r.id for r in reversed(created)]
    page1 = store.list("alice", limit=3, offset=0)
    page2 = store.list("alice", limit=3, offset=3)
    page3 = store.list("alice", limit=3, offset=6)
    assert page1.total == page2.total == 7
    assert [r.id for r in page1.records + page2.records + page3.records] == newest_first
    assert all(r.owner == "alice" for r in page1.records)
    assert store.list("carol").total == 0


def test_update_writes_under_lock_and_stamps_updated_at(store: JobStore, clock: FakeClock):
    record = create_job(store, make_record())
    clock.advance(5)
    new = store.update(record.id, lambda r: r.evolve(progress=0.25, stage="train"))
    assert new.progress == 0.25 and new.stage == "train" and new.updated_at == clock()
    assert store.get(record.id) == new


def test_update_that_returns_the_same_record_writes_nothing(store: JobStore, clock: FakeClock):
    record = create_job(store, make_record())
    before = store.record_path(record.id).stat().st_mtime_ns
    clock.advance(5)
    assert store.update(record.id, lambda r: r) == record
    assert store.record_path(record.id).stat().st_mtime_ns == before


def test_update_that_raises_leaves_the_record(store: JobStore):
    record = create_job(store, make_record())

    def broken(r: JobRecord) -> JobRecord:
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        store.update(record.id, broken)
    assert store.get(record.id) == record


def test_update_cannot_change_the_id(store: JobStore):
    record = create_job(store, make_record())
    with pytest.raises(ValueError):
        store.update(record.id, lambda r: r.evolve(id=new_job_id()))


def _increment_attempts(root: str, job_id: str, times: int) -> None:
    store = JobStore(root)
    for _ in range(times):
        store.update(job_id, lambda r: r.evolve(attempts=r.attempts + 1))


def test_concurrent_updates_from_two_processes_lose_nothing(tmp_path: Path):
    store = JobStore(tmp_path / "store")
    record = create_job(store, make_record())
    ctx = multiprocessing.get_context("fork")
    workers = [ctx.Process(target=_increment_attempts, args=(str(store.root), record.id, 100)) for _ in range(2)]
    for w in workers:
        w.start()
    for w in workers:
        w.join(timeout=60)
        assert w.exitcode == 0
    assert store.require(record.id).attempts == 200


def test_delete_removes_everything(store: JobStore):
    record = create_job(store, make_record())
    store.out_dir(record.id).mkdir()
    (store.out_dir(record.id) / "mesh.ply").write_bytes(b"x")
    assert store.delete(record.id)
    assert store.get(record.id) is None
    assert not store.job_dir(record.id).exists()
    assert list(store.trash_dir.iterdir()) == []
    assert store.list("alice").total == 0
    assert not store.delete(record.id)
    with pytest.raises(JobNotFound):
        store.update(record.id, lambda r: r)


def test_describe_artifacts_lists_known_files_with_hashes(tmp_path: Path):
    (tmp_path / "mesh.ply").write_bytes(b"ply data")
    (tmp_path / "report.html").write_text("<html></html>")
    (tmp_path / "notes.txt").write_text("not an artifact")
    refs = describe_artifacts(tmp_path)
    assert [r.name for r in refs] == ["mesh.ply", "report.html"]
    assert refs[0].size == 8 and refs[0].sha256 == file_sha256(tmp_path / "mesh.ply")
    assert all(r.name in ARTIFACT_FILES for r in refs)


def test_artifact_files_are_served_once_published(store: JobStore):
    record = create_job(store, make_record())
    out = store.out_dir(record.id)
    out.mkdir()
    (out / "mesh.glb").write_bytes(b"glb!")
    assert store.artifact(record, "mesh.glb") is None
    published = store.update(record.id, lambda r: r.evolve(artifacts=describe_artifacts(out)))
    served = store.artifact(published, "mesh.glb")
    assert served.path == out / "mesh.glb" and served.size == 4 and served.sha256 == file_sha256(out / "mesh.glb")
    assert store.artifact(published, "mesh.obj") is None
    bogus = published.evolve(artifacts=[ArtifactRef(name="../record.json", size=1, sha256="0" * 64)])
    assert store.artifact(bogus, "../record.json") is None


def test_archives_are_deterministic_cached_and_rebuilt_when_the_folder_changes(store: JobStore):
    record = create_job(store, make_record())
    assert store.artifact(record, "cameras.zip") is None
    cameras = store.out_dir(record.id) / "cameras"
    (cameras / "sparse").mkdir(parents=True)
    (cameras / "transforms.json").write_text("{}")
    (cameras / "sparse" / "cameras.txt").write_text("# cams\n")
    first = store.artifact(record, "cameras.zip")
    with zipfile.ZipFile(first.path) as zf:
        assert sorted(zf.namelist()) == ["sparse/cameras.txt", "transforms.json"]
        assert zf.read("sparse/cameras.txt") == b"# cams\n"
    assert first.sha256 == file_sha256(first.path) and first.size == first.path.stat().st_size

    mtime = first.path.stat().st_mtime_ns
    assert store.artifact(record, "cameras.zip") == first
    assert first.path.stat().st_mtime_ns == mtime

    first.path.unlink()
    rebuilt = store.artifact(record, "cameras.zip")
    assert rebuilt.sha256 == first.sha256

    (cameras / "extra.txt").write_text("more")
    changed = store.artifact(record, "cameras.zip")
    assert changed.sha256 != first.sha256
    with zipfile.ZipFile(changed.path) as zf:
        assert "extra.txt" in zf.namelist()


def test_purge_staging_and_ping(store: JobStore):
    old = store.new_staging()
    assert store.purge_staging(older_than_s=3600) == 0
    assert store.purge_staging(older_than_s=-1) == 1
    assert not old.exists()
    assert store.ping()
    store.staging_dir.rmdir()
    assert not store.ping()
