"""`run_reconstruction`: the entry point the CLI and the worker share (cancel, resume, errors)."""

from __future__ import annotations

import pytest
from fixtures import box_room
from g4splat_shared.enums import InpainterBackend, Method, Preset, StageStatus

from g4splat.errors import UserError
from g4splat.pipeline.context import JobCanceled
from g4splat.pipeline.manifest import Manifest
from g4splat.pipeline.methods import available_methods, default_method, stages_for
from g4splat.pipeline.reconstruct import job_config, run_reconstruction
from g4splat.pipeline.runner import stage_is_done


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    return box_room.write_scene(tmp_path_factory.mktemp("scene"), count=12, width=128, height=96, train=4)


class Progress:
    def __init__(self, cancel_in: str | None = None) -> None:
        self.events: list[tuple[str, str]] = []
        self.cancel_in = cancel_in
        self.canceled = False

    def stage_started(self, name, index, total):
        self.events.append(("start", name))

    def stage_progress(self, name, fraction, message=""):
        if name == self.cancel_in and fraction > 0:
            self.canceled = True

    def stage_finished(self, name, seconds, skipped):
        self.events.append(("skip" if skipped else "done", name))


def test_cancel_during_training_then_resume(scene, tmp_path):
    progress = Progress(cancel_in="train")
    with pytest.raises(JobCanceled):
        run_reconstruction(
            scene, tmp_path, method=Method.TWO_DGS, preset=Preset.TEST, seed=1,
            progress=progress, is_canceled=lambda: progress.canceled,
        )  # fmt: skip
    assert stage_is_done(tmp_path, "points") and not stage_is_done(tmp_path, "train")
    assert not (tmp_path / "work" / "train" / "surfels.pt").exists(), "a canceled stage publishes nothing"
    record = Manifest.load(tmp_path)
    assert {s.name: s.status for s in record.stages}["train"] is StageStatus.PENDING

    again = Progress()
    manifest = run_reconstruction(
        scene, tmp_path, method=Method.TWO_DGS, preset=Preset.TEST, seed=1, progress=again,
        inpainter=InpainterBackend.MOCK,
    )  # fmt: skip
    assert ("skip", "poses") in again.events and ("skip", "points") in again.events
    assert ("done", "train") in again.events and ("done", "eval") in again.events
    assert all(s.status is StageStatus.DONE for s in manifest.stages)
    assert any("inpainter mock unused" in n for n in manifest.notes)


def test_methods_registry():
    available = available_methods()
    assert {Method.TWO_DGS, Method.MATCHA, Method.PM} <= set(available)
    assert default_method() is available[0], "the default is the most complete method that exists"
    assert available.index(Method.PM) < available.index(Method.MATCHA) < available.index(Method.TWO_DGS)
    names = [s.name for s in stages_for("2dgs")]
    assert names == ["ingest", "poses", "points", "train", "render_test", "mesh", "export", "eval"]
    with pytest.raises(UserError, match="not available yet"):
        stages_for(Method.G4SPLAT)
    with pytest.raises(UserError, match="unknown method"):
        stages_for("nope")


def test_job_config_applies_views_and_overrides():
    config = job_config(Preset.TEST, views=3, overrides={"device": "cpu", "mesh": {"resolution": 64}})
    assert config.poses.views == 3 and config.mesh.resolution == 64 and config.device == "cpu"
    assert job_config(Preset.PAPER).mesh.resolution == 1024
    with pytest.raises(UserError, match="invalid configuration"):
        job_config(Preset.TEST, overrides={"mesh": {"resolution": -1}})


def test_missing_input_is_a_user_error(tmp_path):
    with pytest.raises(UserError, match="input not found") as err:
        run_reconstruction(tmp_path / "none", tmp_path / "out", method=Method.TWO_DGS, preset=Preset.TEST, seed=0)
    assert err.value.code == "input_missing"
    assert not (tmp_path / "out").exists()
