"""A job store on a temporary folder with a fake clock."""

from __future__ import annotations

from pathlib import Path

import pytest
from g4splat_shared.artifact_store import JobStore
from job_store_factories import FakeClock


@pytest.fixture
def clock() -> FakeClock:
    return FakeClock()


@pytest.fixture
def store(tmp_path: Path, clock: FakeClock) -> JobStore:
    return JobStore(tmp_path / "store", clock=clock)
