"""`keep_or_restore_planes`: a loop's first run keeps work/planes, a later run puts it back."""

from __future__ import annotations

from g4splat_shared.atomic import atomic_write_bytes

from g4splat.generative.planes_before import COMPLETE_MARKER, keep_or_restore_planes
from g4splat.job.layout import PLANES_DIR, loop_planes_before


def write(path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, data)


def test_a_second_run_finds_the_planes_of_the_first(tmp_path):
    planes = tmp_path / PLANES_DIR
    write(planes / "planes_index.json", b"index before")
    write(planes / "0001.depth.npy", b"depth before")
    assert keep_or_restore_planes(tmp_path, 1) is False
    # What the loop does: rewrite a view, add a generated one.
    write(planes / "0001.depth.npy", b"depth after")
    write(planes / "loop1_000.depth.npy", b"generated")
    write(planes / "planes_index.json", b"index after")

    assert keep_or_restore_planes(tmp_path, 1) is True
    assert sorted(p.name for p in planes.iterdir()) == ["0001.depth.npy", "planes_index.json"]
    assert (planes / "0001.depth.npy").read_bytes() == b"depth before"
    assert (planes / "planes_index.json").read_bytes() == b"index before"
    assert (loop_planes_before(tmp_path, 1) / "0001.depth.npy").read_bytes() == b"depth before"


def test_an_interrupted_copy_is_made_again_from_the_planes(tmp_path):
    planes = tmp_path / PLANES_DIR
    write(planes / "planes_index.json", b"index")
    kept = loop_planes_before(tmp_path, 2)
    write(kept / "stale.npy", b"half a copy, no marker")
    assert keep_or_restore_planes(tmp_path, 2) is False
    assert sorted(p.name for p in kept.iterdir()) == sorted([COMPLETE_MARKER, "planes_index.json"])


def test_a_job_without_planes_keeps_nothing(tmp_path):
    assert keep_or_restore_planes(tmp_path, 1) is False
    assert not loop_planes_before(tmp_path, 1).exists()
