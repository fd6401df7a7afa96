"""What a stage receives: where to read and write, the config, the seed, progress and cancel."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from g4splat_shared.enums import InpainterBackend, Method, Preset

from g4splat.job.inpaint import Inpainter
from g4splat.job.layout import stage_dir

DEFAULT_INPAINTER = InpainterBackend.OPENCV
"""The inpainter of a job that names none: weight-free, as the inpaint workers' default."""


class JobCanceled(Exception):
    """Raised inside a stage when the job was canceled (or its lease lost) while it ran."""


class ProgressSink(Protocol):
    """Where progress goes: a bar on the CLI, events and the job record in the service."""

    def stage_started(self, name: str, index: int, total: int) -> None: ...

    def stage_progress(self, name: str, fraction: float, message: str = "") -> None: ...

    def stage_finished(self, name: str, seconds: float, skipped: bool) -> None: ...


class SilentProgress:
    def stage_started(self, name: str, index: int, total: int) -> None:
        pass

    def stage_progress(self, name: str, fraction: float, message: str = "") -> None:
        pass

    def stage_finished(self, name: str, seconds: float, skipped: bool) -> None:
        pass


def _never_canceled() -> bool:
    return False


@dataclass
class JobContext:
    """The job as a stage sees it.

    Attributes:
        scene_dir: the input scene folder (after ingest, a scene folder in the contract layout).
        out_dir: the output folder; each stage writes under it.
        config: the resolved configuration, a `g4splat.config.PipelineConfig` (that tree
            composes every stage's section, so it lives above the stages; each stage reads its
            own section, `ctx.config.<stage>`, and the shared `device` and `raster`).
        method, preset, seed: as in the manifest.
        inpainter: the backend that completes novel views (methods with the generative loop).
        inpaint_client: who answers the inpaint requests of those methods (in this process or
            through the queues); the caller that builds the job passes it.
        progress: where `report` sends progress.
        is_canceled: polled by `check`; the service makes it read the job record and the lease.
        notes: fallbacks and warnings, copied into the manifest.
    """

    scene_dir: Path
    out_dir: Path
    config: Any
    method: Method
    preset: Preset
    seed: int
    inpainter: InpainterBackend = DEFAULT_INPAINTER
    inpaint_client: Inpainter | None = None
    progress: ProgressSink = field(default_factory=SilentProgress)
    is_canceled: Callable[[], bool] = _never_canceled
    notes: list[str] = field(default_factory=list)
    current_stage: str = ""

    def check(self) -> None:
        """Raise `JobCanceled` if the job should stop; stages call it inside long loops."""
        if self.is_canceled():
            raise JobCanceled(f"job canceled during stage {self.current_stage!r}")

    def report(self, fraction: float, message: str = "") -> None:
        """Report progress of the current stage (0..1) and check for cancellation."""
        self.progress.stage_progress(self.current_stage, min(max(fraction, 0.0), 1.0), message)
        self.check()

    def note(self, text: str) -> None:
        if text not in self.notes:
            self.notes.append(text)

    def stage_dir(self, name: str) -> Path:
        """A private working folder for a stage's intermediate files (checkpoints)."""
        path = stage_dir(self.out_dir, name)
        path.mkdir(parents=True, exist_ok=True)
        return path
