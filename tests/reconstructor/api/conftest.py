"""Fixtures of the API tests: the real app over a real store in tmp_path and a real Redis.

Only the hand-off to Celery is faked (`enqueued` records the job ids it was given).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from api_helpers import ALICE_KEY, BOB_KEY, LOOPBACK_CLIENT
from fastapi.testclient import TestClient
from g4splat_shared.artifact_store import JobStore

from g4splat.api.app import create_app
from g4splat.core.settings import ApiKey, Settings, hash_api_key

# Small limits so that the refusal tests stay fast.
TEST_LIMITS = dict(
    max_file_bytes=8 << 20,
    max_total_bytes=16 << 20,
    max_files=12,
    max_image_pixels=640 * 480,
    max_zip_ratio=200.0,
    events_block_ms=100,
    events_poll_s=0.05,
    events_keepalive_s=5.0,
)


@pytest.fixture
def enqueued(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Job ids handed to `enqueue_reconstruction`, in order (nothing reaches Celery)."""
    from g4splat.worker import enqueue

    calls: list[str] = []

    def fake_enqueue(settings: Settings, job_id: str) -> None:
        calls.append(job_id)

    monkeypatch.setattr(enqueue, "enqueue_reconstruction", fake_enqueue)
    return calls


@pytest.fixture
def make_settings(tmp_path: Path, redis_url: str) -> Callable[..., Settings]:
    def make(**changes: object) -> Settings:
        values = dict(TEST_LIMITS, artifact_root=tmp_path / "store", redis_url=redis_url)
        values.update(changes)
        return Settings(**values)

    return make


@pytest.fixture
def settings(make_settings: Callable[..., Settings]) -> Settings:
    return make_settings()


@pytest.fixture
def store(settings: Settings) -> JobStore:
    return JobStore(settings.artifact_root)


@pytest.fixture
def client(settings: Settings, enqueued: list[str]) -> Iterator[TestClient]:
    """No API keys, called from loopback: every request is owner 'local'."""
    with TestClient(create_app(settings), client=LOOPBACK_CLIENT) as test_client:
        yield test_client


@pytest.fixture
def keyed_settings(make_settings: Callable[..., Settings]) -> Settings:
    keys = [ApiKey(owner="alice", sha256=hash_api_key(ALICE_KEY)), ApiKey(owner="bob", sha256=hash_api_key(BOB_KEY))]
    return make_settings(api_keys=keys, host="0.0.0.0")


@pytest.fixture
def keyed_client(keyed_settings: Settings, enqueued: list[str]) -> Iterator[TestClient]:
    """API keys for alice and bob, called from a non-loopback address."""
    with TestClient(create_app(keyed_settings), client=("203.0.113.7", 40000)) as test_client:
        yield test_client
