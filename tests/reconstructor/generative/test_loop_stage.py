"""`g4splat run --method g4splat --preset test --inpainter mock` on a tiny procedural room: three
generative loops, their records and completions, a resume that asks the inpainter nothing,
report.html and the generated views in `cameras/`."""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest
import torch
from g4splat_shared.enums import StageStatus

from g4splat.cli import main
from g4splat.generative import files
from g4splat.generative.report import REPORT_FILE
from g4splat.inpaint import client as inpaint_client
from g4splat.inpaint.client import InpaintClient, InProcessTransport
from g4splat.job import layout
from g4splat.job.layout import current_surfels_path, done_marker
from g4splat.job.manifest import Manifest
from g4splat_inpainter.backends.mock import mock_fill

pytestmark = pytest.mark.slow

LOOPS = ("loop1", "loop2", "loop3")


class CountingTransport:
    """The in-process inpainter, counting the requests that reach it."""

    def __init__(self) -> None:
        self.inner = InProcessTransport()
        self.requests: list[str] = []

    def run(self, request, images):
        self.requests.append(request.request_id)
        return self.inner.run(request, images)


def run_cli(argv: list[str], transport: CountingTransport) -> None:
    """`g4splat ARGV`, its in-process inpaint client sending through `transport`."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(inpaint_client, "in_process_client", lambda *args, **kwargs: InpaintClient(transport))
        assert main(argv) == 0


def run_g4splat(scene, out, transport: CountingTransport) -> None:
    argv = ["run", "--input", str(scene), "--out", str(out), "--method", "g4splat", "--preset", "test",
            "--inpainter", "mock", "--quiet"]  # fmt: skip
    run_cli(argv, transport)


@pytest.fixture(scope="module")
def tiny_room(tmp_path_factory):
    root = tmp_path_factory.mktemp("room") / "living"
    assert main(["scene", "synth", "--out", str(root), "--seed", "1", "--kind", "living",
                 "--views", "20", "--width", "160", "--height", "120"]) == 0  # fmt: skip
    return root


@pytest.fixture(scope="module")
def first_run(tiny_room, tmp_path_factory):
    out = tmp_path_factory.mktemp("g4splat")
    transport = CountingTransport()
    run_g4splat(tiny_room, out, transport)
    return out, transport


def test_three_loops_run_between_training_and_the_test_renders(first_run):
    out, _ = first_run
    manifest = Manifest.load(out)
    names = [s.name for s in manifest.stages]
    assert names[names.index("train") + 1 : names.index("render_test")] == list(LOOPS)
    assert all(s.status is StageStatus.DONE for s in manifest.stages)
    assert manifest.config["generative"]["mask_source"] == "visibility", "the method's variant is recorded"
    assert manifest.config["generative"]["camera_source"] == "planes_and_ellipse"
    assert current_surfels_path(out) == layout.loop_checkpoint(out, 3), "later stages read the last loop's surfels"
    assert (out / "mesh.ply").stat().st_size > 0
    summaries = {s.name: s.summary for s in manifest.stages}
    for name in LOOPS:
        assert summaries[name]["inpainter"] == "mock"
        assert summaries[name]["train_iterations"] == 10
        assert summaries[name]["depth_sources"] == {"plane-aware": 5}


def test_each_loop_records_its_views_and_their_mock_completions(first_run):
    out, transport = first_run
    request_ids = []
    trained = 0
    for k in (1, 2, 3):
        doc = files.load_loop_record(out, k)
        record = files.load_inpaint_record(out, k)
        assert doc is not None and record is not None and doc["inpaint"] == record.to_json()
        assert 1 <= len(record.views) <= 2, "views_per_loop of the test preset"
        assert sum(record.candidates.values()) >= len(record.views)
        trained += len(record.views)
        assert doc["generated_views_trained"] == trained, "every loop trains on all generated views so far"
        request_ids.append(record.request_id)
        for index, view in enumerate(record.views):
            assert view.name == files.generated_name(k, index) and (view.camera.width, view.camera.height) == (64, 64)
            assert 0.0 <= view.invisible_fraction <= 1.0
            render = files.read_png(files.view_file(out, k, view.name, "render.png"))
            seen = files.read_mask(files.view_file(out, k, view.name, "mask.png"))
            completed = files.read_png(files.view_file(out, k, view.name, "completed.png"))
            # The mock keeps seen pixels and paints its seeded pattern (seed + loop) elsewhere.
            np.testing.assert_array_equal(completed[seen], render[seen])
            np.testing.assert_array_equal(completed[~seen], mock_fill(k, index, 64, 64)[~seen])
            depth = files.load_npy(files.view_file(out, k, view.name, "completed_depth.npy"))
            assert depth.shape == (64, 64) and not np.any(depth == 0), "unknown depth is NaN, never 0"
    assert transport.requests == request_ids, "one request per loop, in loop order"
    assert len(set(request_ids)) == 3


def test_a_resumed_job_asks_the_inpainter_nothing(first_run, tiny_room, tmp_path):
    out, _ = first_run
    copy = tmp_path / "out"
    shutil.copytree(out, copy)
    for name in (*LOOPS, "render_test", "mesh", "export", "eval"):
        done_marker(copy, name).unlink()
    stamps = {p: p.stat().st_mtime_ns for p in (copy / "work").glob("loop*/views/*.completed.png")}
    assert stamps
    transport = CountingTransport()
    run_g4splat(tiny_room, copy, transport)
    assert transport.requests == []
    assert all(p.stat().st_mtime_ns == t for p, t in stamps.items())
    for k in (1, 2, 3):
        assert files.load_inpaint_record(copy, k).to_json() == files.load_inpaint_record(out, k).to_json()
    assert any("reused" in n for n in Manifest.load(copy).notes)


def test_loops_rerun_from_the_planes_they_first_started_with(first_run, tiny_room, tmp_path):
    """Each loop rewrites the published planes (its generated views join them): a loop run
    again, as after a worker died in it, must read them as they were when it first started, so
    that it trains on the same supervision and ends with the same surfels and planes."""
    out, _ = first_run
    copy = tmp_path / "out"
    shutil.copytree(out, copy)
    for name in (*LOOPS, "render_test", "mesh", "export", "eval"):
        done_marker(copy, name).unlink()
    run_g4splat(tiny_room, copy, CountingTransport())
    for k in (1, 2, 3):
        first, again = (torch.load(layout.loop_checkpoint(o, k), weights_only=False) for o in (out, copy))
        assert_same_tensors(first, again, f"loop {k} surfels")
    planes = sorted(p.relative_to(out) for p in (out / layout.PLANES_DIR).rglob("*") if p.is_file())
    assert planes == sorted(p.relative_to(copy) for p in (copy / layout.PLANES_DIR).rglob("*") if p.is_file())
    changed = [str(p) for p in planes if (out / p).read_bytes() != (copy / p).read_bytes()]
    assert not changed, f"planes files differ after the rerun: {changed[:5]}"


def assert_same_tensors(a, b, where: str) -> None:
    if isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and torch.equal(a, b), where
    elif isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for key in a:
            assert_same_tensors(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, list | tuple):
        assert isinstance(b, list | tuple) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same_tensors(x, y, f"{where}[{i}]")


def test_report_shows_every_loop_with_its_thumbnails(first_run):
    out, _ = first_run
    page = (out / REPORT_FILE).read_text()
    for k in (1, 2, 3):
        assert f"Loop {k}" in page
        assert files.load_inpaint_record(out, k).request_id in page
    sources = re.findall(r"<img src='([^']+)'", page)
    views = sum(len(files.load_inpaint_record(out, k).views) for k in (1, 2, 3))
    assert len(sources) == 4 * views, "render, mask, completion and trained colours per view"
    assert all((out / src).is_file() and src.startswith("report/") for src in sources)


def test_cameras_lists_the_generated_views(first_run, tiny_room):
    out, _ = first_run
    frames = [f["file_path"] for f in json.loads((out / "cameras" / "transforms.json").read_text())["frames"]]
    split = json.loads((tiny_room / "split.json").read_text())
    generated = [v.name for k in (1, 2, 3) for v in files.load_inpaint_record(out, k).views]
    assert frames == [f"images/{n}" for n in split["train"]] + [f"generated/{n}" for n in generated]
    images_txt = (out / "cameras" / "images.txt").read_text()
    for name in generated:
        assert f"generated/{name}" in images_txt
        assert (out / "cameras" / "generated" / name).is_file()
    summary = next(s.summary for s in Manifest.load(out).stages if s.name == "export")
    assert summary["generated_cameras"] == len(generated)


def test_gp_masks_by_alpha_and_takes_the_ellipse_only(tiny_room, tmp_path):
    from g4splat_shared.enums import Method, Preset

    from g4splat.generative.visibility_mask import alpha_mask
    from g4splat.methods.reconstruct import job_config
    from g4splat.render.checkpoint import load_checkpoint
    from g4splat.render.surfels import render_surfels

    argv = ["run", "--input", str(tiny_room), "--out", str(tmp_path), "--method", "gp", "--preset", "test",
            "--inpainter", "mock", "--set", "generative.loops=1", "--quiet"]  # fmt: skip
    transport = CountingTransport()
    run_cli(argv, transport)
    manifest = Manifest.load(tmp_path)
    names = [s.name for s in manifest.stages]
    assert "planes" not in names and names[names.index("train") + 1] == "loop1" and "loop2" not in names
    record = files.load_inpaint_record(tmp_path, 1)
    assert record.candidates == {"plane": 0, "ellipse": 8} and len(transport.requests) == 1
    assert not (layout.loop_dir(tmp_path, 1) / "visibility_grid.npz").exists(), "alpha masks need no grid"
    assert files.load_loop_record(tmp_path, 1)["depth_sources"] == {"chart": 5}
    config = job_config(Preset.TEST, method=Method.GP).generative
    model, _ = load_checkpoint(tmp_path / "work" / "train" / "surfels.pt")
    for view in record.views:
        render = render_surfels(model, view.camera, backend="cpu")
        np.testing.assert_array_equal(
            files.read_mask(files.view_file(tmp_path, 1, view.name, "mask.png")), alpha_mask(render.alpha, config)
        )
        # Without colour consistency the view trains on the completion itself.
        np.testing.assert_array_equal(
            files.read_png(files.view_file(tmp_path, 1, view.name, "image.png")),
            files.read_png(files.view_file(tmp_path, 1, view.name, "completed.png")),
        )
