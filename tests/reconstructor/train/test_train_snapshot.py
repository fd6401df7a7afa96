"""A training stopped at a snapshot and resumed from it ends bit-identical to one never stopped."""

from __future__ import annotations

import test_train_trainer as trainer_tests
import torch
from test_train_trainer import TORCH, initial_model

from g4splat.render.surfel_model import SurfelModel
from g4splat.train.config import TrainConfig
from g4splat.train.snapshot import TrainSnapshot, load_snapshot, save_snapshot
from g4splat.train.trainer import train_surfels

scene = trainer_tests.scene  # the same three views of a coloured plane
deterministic_torch = trainer_tests.deterministic_torch

# Densification (clones, splits, prunes), an opacity reset and SH steps all fall on both sides
# of the snapshot taken at iteration 12.
CONFIG = TrainConfig(
    iterations=24, history_interval=3, densify_from=5, densify_until=20, densification_interval=5,
    densify_grad_threshold=1e-6, opacity_reset_interval=15, sh_increase_interval=8, snapshot_interval_s=1e-9,
)  # fmt: skip


def test_resuming_from_a_snapshot_is_bit_identical_to_never_stopping(scene, deterministic_torch, tmp_path):
    views, points, cams = scene
    snapshots: list[TrainSnapshot] = []
    whole = train_surfels(initial_model(views, points, cams), views, CONFIG, seed=3, raster=TORCH,
                          on_snapshot=snapshots.append, fingerprint="run")  # fmt: skip
    assert [s.iteration for s in snapshots] == list(range(1, 24)), "one per iteration, none after the last"
    assert whole.densifications and whole.model.num_surfels > 42

    path = save_snapshot(snapshots[11], tmp_path / "snapshot.pt")
    loaded = load_snapshot(path, "run")
    assert loaded is not None and loaded.iteration == 12
    resumed = train_surfels(SurfelModel.from_state(loaded.model), views, CONFIG, seed=3, raster=TORCH, resume=loaded)

    assert resumed.iterations == whole.iterations == 24
    assert resumed.model.num_surfels == whole.model.num_surfels
    for name in SurfelModel.PARAMETER_NAMES:
        assert torch.equal(getattr(resumed.model, name), getattr(whole.model, name)), name
    assert resumed.model.active_sh_degree == whole.model.active_sh_degree
    assert resumed.history == whole.history and resumed.densifications == whole.densifications
    assert resumed.final_losses == whole.final_losses and resumed.extent == whole.extent


def test_a_snapshot_of_another_run_is_not_resumed(scene, tmp_path):
    views, points, cams = scene
    snapshots: list[TrainSnapshot] = []
    train_surfels(initial_model(views, points, cams), views, CONFIG.model_copy(update={"iterations": 4}), seed=0,
                  raster=TORCH, on_snapshot=snapshots.append, fingerprint="first")  # fmt: skip
    path = save_snapshot(snapshots[-1], tmp_path / "snapshot.pt")
    assert load_snapshot(path, "second") is None
    assert load_snapshot(tmp_path / "absent.pt", "first") is None
    assert load_snapshot(path, "first") is not None


def test_no_snapshot_before_its_interval(scene):
    views, points, cams = scene
    snapshots: list[TrainSnapshot] = []
    config = CONFIG.model_copy(update={"iterations": 6, "snapshot_interval_s": 3600.0})
    train_surfels(initial_model(views, points, cams), views, config, seed=0, raster=TORCH, on_snapshot=snapshots.append)
    assert snapshots == []
