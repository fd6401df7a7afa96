from __future__ import annotations

import json

import pytest

from g4splat.bench.recon import mean_of, parse_scenes, scene_result
from g4splat.core.errors import UserError
from g4splat.job.manifest import Manifest, StageRecord


def test_scene_list_is_parsed_and_checked():
    assert parse_scenes("living:1, office:2,bedroom:-3") == [("living", 1), ("office", 2), ("bedroom", -3)]
    with pytest.raises(UserError, match="kind:seed"):
        parse_scenes("living")
    with pytest.raises(UserError, match="unknown room kind"):
        parse_scenes("garage:1")
    with pytest.raises(UserError, match="no scene"):
        parse_scenes(" , ")


def test_scene_result_reads_metrics_and_stage_times(tmp_path):
    metrics = {
        "mesh": {"reference": {"chamfer_cm": 4.0, "fscore_pct": 60.0, "normal_consistency": 0.8}, "samples": None},
        "rendering": {"mean": {"psnr_db": 20.0, "ssim": 0.7}},
        "depth": None,
    }
    (tmp_path / "metrics.json").write_text(json.dumps(metrics))
    manifest = Manifest(
        input="x", method="2dgs", preset="cpu", seed=0, config={},
        stages=[StageRecord(name="train", seconds=3.0), StageRecord(name="mesh", seconds=1.5)],
    )  # fmt: skip
    result = scene_result(tmp_path, manifest)
    assert result["reference.chamfer_cm"] == 4.0 and result["samples.fscore_pct"] is None
    assert result["psnr_db"] == 20.0 and result["depth_abs_rel"] is None
    assert result["stage_seconds"] == {"train": 3.0, "mesh": 1.5} and result["total_seconds"] == 4.5

    other = dict(result, psnr_db=10.0, total_seconds=1.5)
    mean = mean_of([result, other])
    assert mean["psnr_db"] == 15.0 and mean["total_seconds"] == 3.0 and mean["depth_abs_rel"] is None
    assert "stage_seconds" not in mean
