"""`run_reconstruction`: the entry point the CLI and the worker share (cancel, resume, errors)."""

from __future__ import annotations

import pytest
from g4splat_shared.enums import InpainterBackend, Method, Preset, StageStatus

from fixtures import box_room
from g4splat.core.errors import UserError
from g4splat.generative.config import CameraSource, MaskSource
from g4splat.job.context import JobCanceled
from g4splat.job.manifest import Manifest
from g4splat.job.runner import stage_is_done
from g4splat.methods.reconstruct import job_config, run_reconstruction
from g4splat.methods.registry import available_methods, default_method, stages_for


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
    assert set(available) == set(Method), "every method runs end to end"
    assert default_method() is Method.G4SPLAT is available[0], "the default is the most complete method"
    assert available.index(Method.PM) < available.index(Method.MATCHA) < available.index(Method.TWO_DGS)
    names = [s.name for s in stages_for("2dgs")]
    assert names == ["ingest", "poses", "points", "train", "render_test", "mesh", "export", "eval"]
    pm = [s.name for s in stages_for(Method.PM)]
    matcha = [s.name for s in stages_for(Method.MATCHA)]
    for method, base in ((Method.GP, matcha), (Method.PM_GP, pm), (Method.G4SPLAT, pm)):
        names = [s.name for s in stages_for(method)]
        at = names.index("train") + 1
        assert names[at : at + 3] == ["loop1", "loop2", "loop3"], "loops follow train, before render_test"
        assert names[at + 3] == "render_test"
        assert [n for n in names if not n.startswith("loop")] == base
    assert [s.name for s in stages_for(Method.G4SPLAT, loops=1)].count("loop1") == 1
    assert not any(s.name.startswith("loop") for s in stages_for(Method.G4SPLAT, loops=0))
    with pytest.raises(UserError, match="unknown method"):
        stages_for("nope")


def test_methods_set_their_generative_variant():
    gp = job_config(Preset.TEST, method=Method.GP).generative
    pm_gp = job_config(Preset.TEST, method=Method.PM_GP).generative
    full = job_config(Preset.TEST, method=Method.G4SPLAT).generative
    assert gp == pm_gp
    assert (gp.mask_source, gp.camera_source, gp.colour_consistency) == (
        MaskSource.ALPHA, CameraSource.ELLIPSE, False,
    )  # fmt: skip
    assert (full.mask_source, full.camera_source, full.colour_consistency) == (
        MaskSource.VISIBILITY, CameraSource.PLANES_AND_ELLIPSE, True,
    )  # fmt: skip
    # The caller's overrides win over the method's; the preset's settings stay.
    mine = job_config(Preset.TEST, method=Method.GP, overrides={"generative": {"mask_source": "visibility"}})
    assert mine.generative.mask_source is MaskSource.VISIBILITY and mine.generative.camera_source is CameraSource.ELLIPSE
    assert mine.generative.grid_resolution == job_config(Preset.TEST).generative.grid_resolution == 24


def test_job_config_applies_views_and_overrides():
    overrides = {"device": "cpu", "mesh": {"resolution": 64}, "poses": {"min_points": 10}}
    config = job_config(Preset.TEST, views=3, overrides=overrides)
    assert config.poses.views == 3 and config.mesh.resolution == 64 and config.device == "cpu"
    assert config.poses.min_points == 10
    assert overrides["poses"] == {"min_points": 10}, "the caller's overrides are not changed"
    assert job_config(Preset.PAPER).mesh.resolution == 1024
    with pytest.raises(UserError, match="invalid configuration"):
        job_config(Preset.TEST, overrides={"mesh": {"resolution": -1}})


def test_missing_input_is_a_user_error(tmp_path):
    with pytest.raises(UserError, match="input not found") as err:
        run_reconstruction(tmp_path / "none", tmp_path / "out", method=Method.TWO_DGS, preset=Preset.TEST, seed=0)
    assert err.value.code == "input_missing"
    assert not (tmp_path / "out").exists()
