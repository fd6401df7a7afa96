"""Jobs in a real store, run by fake pipelines built on the real stage runner."""

from __future__ import annotations

import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from g4splat_shared.artifact_store import JobStore
from g4splat_shared.atomic import atomic_write_text
from g4splat_shared.enums import Method, Preset
from g4splat_shared.jobs import InputKind, JobInput, JobRecord, new_job_id

from g4splat.config import PipelineConfig
from g4splat.core.errors import UserError
from g4splat.job.context import JobContext
from g4splat.job.runner import run_stages


def create_job(store: JobStore, **fields) -> JobRecord:
    staging = store.new_staging()
    (staging / "input" / "images").mkdir(parents=True)
    record = JobRecord(
        id=new_job_id(),
        owner="tester",
        method=Method.TWO_DGS,
        preset=Preset.TEST,
        seed=0,
        input=JobInput(kind=InputKind.SCENE, path="input", files=0, images=0, bytes=0, posed=True),
        **fields,
    )
    return store.create(record, staging).record


@dataclass
class Counts:
    """How often each stage ran and each output file was written, across attempts."""

    stages: Counter = field(default_factory=Counter)
    writes: Counter = field(default_factory=Counter)


@dataclass
class WriteStage:
    """Writes `files` into OUT and returns."""

    name: str
    counts: Counts
    files: tuple[str, ...] = ()

    def run(self, ctx: JobContext) -> dict:
        self.counts.stages[self.name] += 1
        for file_name in self.files:
            atomic_write_text(ctx.out_dir / file_name, f"{self.name}:{file_name}\n")
            self.counts.writes[file_name] += 1
        return {"files": list(self.files)}


@dataclass
class SlowStage:
    """Reports progress every `step_s` for `seconds`; sets `entered` when it starts."""

    name: str
    counts: Counts
    seconds: float = 5.0
    step_s: float = 0.02
    entered: threading.Event = field(default_factory=threading.Event)

    def run(self, ctx: JobContext) -> dict:
        self.counts.stages[self.name] += 1
        self.entered.set()
        start = time.monotonic()
        while (elapsed := time.monotonic() - start) < self.seconds:
            ctx.report(elapsed / self.seconds, "working")
            time.sleep(self.step_s)
        return {}


@dataclass
class CrashStage:
    """Dies like a killed worker (a BaseException nothing in the runner catches) `times` times."""

    name: str
    counts: Counts
    times: int = 1

    def run(self, ctx: JobContext) -> dict:
        self.counts.stages[self.name] += 1
        if self.counts.stages[self.name] <= self.times:
            raise SystemExit("simulated worker death")
        return {}


@dataclass
class BadInputStage:
    name: str = "ingest"

    def run(self, ctx: JobContext) -> dict:
        raise UserError("no images in the upload", code="no_images")


def fake_pipeline(stages):
    """A callable with `run_reconstruction`'s signature that runs `stages` with the real runner."""

    def pipeline(input_path: Path, out_dir: Path, *, method, preset, seed, views=None, inpainter=None,
                 progress=None, is_canceled=None, overrides=None):
        ctx = JobContext(
            scene_dir=Path(input_path),
            out_dir=Path(out_dir),
            config=PipelineConfig(),
            method=method,
            preset=preset,
            seed=seed,
            progress=progress,
            is_canceled=is_canceled,
        )
        return run_stages(ctx, stages)

    return pipeline


class RecordedEvents:
    def __init__(self) -> None:
        self.events = []

    def publish(self, job_id, event) -> None:
        self.events.append((job_id, event))

    def types(self):
        return [(e.type.value, e.stage or (e.status.value if e.status else None)) for _, e in self.events]
