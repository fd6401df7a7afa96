"""`g4splat weights tiny --backend seva` then `g4splat run --inpainter seva --weights-dir W` on a
tiny procedural room: every loop's completions come from SEVA (in-process), report.html shows
them, and the seen pixels keep the render."""

from __future__ import annotations

import re

import numpy as np
import pytest

from g4splat.cli import main
from g4splat.generative import files
from g4splat.generative.report import REPORT_FILE
from g4splat.inpaint import client as inpaint_client
from g4splat.inpaint.client import InpaintClient, InProcessTransport
from g4splat.job.manifest import Manifest

pytestmark = pytest.mark.slow


class RecordingTransport:
    """The in-process inpainter, keeping each request's backend and reference count."""

    def __init__(self, weights) -> None:
        self.inner = InProcessTransport(weights)
        self.requests: list[tuple[str, int, int]] = []

    def run(self, request, images):
        self.requests.append((request.backend.value, len(request.references), len(request.targets)))
        return self.inner.run(request, images)


@pytest.fixture(scope="module")
def seva_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("seva_loop")
    weights = tmp / "weights"
    assert main(["weights", "tiny", "--backend", "seva", "--out", str(weights)]) == 0
    room = tmp / "living"
    assert main(["scene", "synth", "--out", str(room), "--seed", "1", "--kind", "living",
                 "--views", "20", "--width", "160", "--height", "120"]) == 0  # fmt: skip
    out = tmp / "out"
    transport = RecordingTransport(weights)
    argv = ["run", "--input", str(room), "--out", str(out), "--method", "g4splat", "--preset", "test",
            "--inpainter", "seva", "--weights-dir", str(weights), "--quiet"]  # fmt: skip
    with pytest.MonkeyPatch.context() as patch:
        # `g4splat run` sends through the recording transport (its in-process client's).
        patch.setattr(inpaint_client, "in_process_client", lambda *args, **kwargs: InpaintClient(transport))
        assert main(argv) == 0
    return out, transport


def test_every_loop_inpaints_with_seva_and_reaches_a_mesh(seva_run):
    out, transport = seva_run
    manifest = Manifest.load(out)
    summaries = {s.name: s.summary for s in manifest.stages}
    assert [summaries[f"loop{k}"]["inpainter"] for k in (1, 2, 3)] == ["seva"] * 3
    assert len(transport.requests) == 3
    assert all(backend == "seva" and refs == 5 and targets >= 1 for backend, refs, targets in transport.requests)
    assert (out / "mesh.ply").stat().st_size > 0


def test_completions_keep_the_seen_pixels_and_fill_the_rest(seva_run):
    out, _ = seva_run
    record = files.load_inpaint_record(out, 1)
    filled = 0
    for view in record.views:
        name = view.camera.name
        render = files.read_png(files.view_file(out, 1, name, "render.png"))[..., :3]
        seen = files.read_mask(files.view_file(out, 1, name, "mask.png"))
        completed = files.read_png(files.view_file(out, 1, name, "completed.png"))[..., :3]
        np.testing.assert_array_equal(completed[seen], render[seen])
        filled += int(np.any(completed[~seen] != render[~seen]))
    assert filled >= 1, "SEVA painted nothing into the unseen pixels"


def test_report_shows_the_seva_completions(seva_run):
    out, _ = seva_run
    page = (out / REPORT_FILE).read_text()
    assert page.count("seva") >= 3
    pictures = re.findall(r"src='([^']*completed\.png)'", page)
    assert len(pictures) >= 3 and {p.split("/")[1] for p in pictures} == {"loop1", "loop2", "loop3"}
    for picture in pictures:
        assert (out / picture).is_file()
        stem = picture.split("/")[-1].removesuffix(".completed.png")
        loop = int(picture.split("/")[1].removeprefix("loop"))
        assert files.view_file(out, loop, stem, "completed.png").is_file()
