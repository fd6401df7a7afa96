"""The compose tests' slow set-up (engine, base image, both images), started in the background
as soon as pytest knows compose tests will run, so that it overlaps the rest of the suite.

A cold set-up is minutes of downloads, disk writes and one compile, most of it waiting on the
network and the disk: run first and alone it would add all of that to the suite's wall time.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from harness import TEST_KEYS, ComposeProject, Engine, EngineUnavailable


@dataclass
class Prepared:
    """What the background set-up made: the engine and base image, and each step's seconds."""

    engine: Engine
    base_image: str
    seconds: dict[str, float] = field(default_factory=dict)


class Preparation:
    """One background thread: `Engine.ensure`, the base image, the reconstructor and the
    diffusion inpainter images. `result()` waits for it and raises what it raised."""

    def __init__(self, workdir: Path) -> None:
        self.workdir = workdir
        self._prepared: Prepared | None = None
        self._engine: Engine | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="compose-preparation", daemon=True)

    def start(self) -> Preparation:
        self._thread.start()
        return self

    def _run(self) -> None:
        try:
            seconds: dict[str, float] = {}
            start = time.monotonic()
            self._engine = Engine.ensure(self.workdir)
            seconds["engine"] = time.monotonic() - start
            start = time.monotonic()
            base = self._engine.base_image()
            seconds["base_image"] = time.monotonic() - start
            builder = ComposeProject(self._engine, base, api_keys=TEST_KEYS)
            seconds["reconstructor_image"] = builder.build()
            seconds["inpainter_image"] = builder.build_inpainter()
            self._prepared = Prepared(self._engine, base, {k: round(v, 1) for k, v in seconds.items()})
        except BaseException as exc:  # handed to the thread that waits in result()
            self._error = exc

    def result(self) -> Prepared:
        self._thread.join()
        if self._error is not None:
            raise self._error
        assert self._prepared is not None
        return self._prepared

    def close(self) -> None:
        """Wait for the set-up, then stop the dockerd it started (if any)."""
        self._thread.join()
        if self._engine is not None:
            self._engine.close()


__all__ = ["EngineUnavailable", "Preparation", "Prepared"]
