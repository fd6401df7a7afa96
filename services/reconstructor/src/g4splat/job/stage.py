"""The stage interface: one entry point that takes the job context and returns a typed result."""

from __future__ import annotations

from typing import Any, Protocol

from g4splat.job.context import JobContext


class Stage(Protocol):
    """A pipeline stage.

    `run` must publish its outputs atomically (temporary name, then rename) and return a
    JSON-serialisable summary; the runner records it and writes the stage's done marker only
    after `run` returns, so a stage interrupted mid-way runs again from its start on resume.
    Stages never call each other: they communicate through files under `ctx.out_dir`.
    """

    name: str

    def run(self, ctx: JobContext) -> dict[str, Any]: ...
