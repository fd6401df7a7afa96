from __future__ import annotations

import json

import pytest
import torch
from g4splat_shared.enums import Method, Preset, StageStatus

from g4splat.config import resolve_config
from g4splat.job.context import JobCanceled, JobContext
from g4splat.job.manifest import Manifest
from g4splat.job.runner import run_stages, stage_is_done


class CountingStage:
    def __init__(self, name: str, calls: list[str], fail: bool = False) -> None:
        self.name = name
        self.calls = calls
        self.fail = fail

    def run(self, ctx: JobContext) -> dict:
        self.calls.append(self.name)
        if self.fail:
            raise RuntimeError("boom")
        (ctx.out_dir / f"{self.name}.txt").write_text(self.name)
        return {"wrote": self.name}


def make_ctx(tmp_path, **kw) -> JobContext:
    return JobContext(
        scene_dir=tmp_path / "scene",
        out_dir=tmp_path / "out",
        config=resolve_config(Preset.TEST),
        method=Method.TWO_DGS,
        preset=Preset.TEST,
        seed=7,
        **kw,
    )


def test_runner_records_stages_and_resumes_after_failure(tmp_path):
    calls: list[str] = []
    ctx = make_ctx(tmp_path)
    stages = [CountingStage("a", calls), CountingStage("b", calls, fail=True)]
    with pytest.raises(RuntimeError):
        run_stages(ctx, stages)
    manifest = Manifest.load(ctx.out_dir)
    assert [s.status for s in manifest.stages] == [StageStatus.DONE, StageStatus.FAILED]
    assert manifest.stages[1].error == "RuntimeError: boom"
    assert stage_is_done(ctx.out_dir, "a") and not stage_is_done(ctx.out_dir, "b")

    stages[1].fail = False
    manifest = run_stages(ctx, stages)
    assert calls == ["a", "b", "b"], "a finished stage must not run again on resume"
    assert [s.status for s in manifest.stages] == [StageStatus.DONE, StageStatus.DONE]
    assert manifest.stages[0].summary == {"wrote": "a"}
    assert all(s.threads == torch.get_num_threads() for s in manifest.stages), "stage times need their thread count"
    saved = json.loads((ctx.out_dir / "manifest.json").read_text())
    assert saved["seed"] == 7 and saved["method"] == "2dgs"


def test_runner_stops_when_canceled(tmp_path):
    calls: list[str] = []
    flag = {"cancel": False}

    class CancelAfterFirst(CountingStage):
        def run(self, ctx):
            out = super().run(ctx)
            flag["cancel"] = True
            return out

    ctx = make_ctx(tmp_path, is_canceled=lambda: flag["cancel"])
    with pytest.raises(JobCanceled):
        run_stages(ctx, [CancelAfterFirst("a", calls), CountingStage("b", calls)])
    assert calls == ["a"]


def test_runner_refuses_folder_of_another_run(tmp_path):
    ctx = make_ctx(tmp_path)
    run_stages(ctx, [CountingStage("a", [])])
    other = make_ctx(tmp_path)
    other.seed = 8
    with pytest.raises(ValueError, match="seed=7"):
        run_stages(other, [CountingStage("a", [])])
