"""Fixtures shared by every test package."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")


def _shared_data_root() -> Path:
    override = os.environ.get("G4SPLAT_SHARED_DATA")
    return Path(override) if override else REPO_ROOT.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """`../shared/data` beside the checkout: real captures; tests using it skip without it."""
    root = _shared_data_root()
    if not root.is_dir():
        pytest.skip(f"real datasets not present at {root} (only beside the development checkout)")
    return root


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO_ROOT


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo):
    """Keeps each test's call report as `item.rep_call`, so fixtures can show logs on failure."""
    report = yield
    if report.when == "call":
        item.rep_call = report
    return report


# Real-process fixtures (redis_server, redis_url, dead_redis_url) for every test package.
pytest_plugins = ["fixtures.redis_server"]
