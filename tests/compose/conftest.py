"""Fixtures of the compose tests: the engine, the built images, the service up, tiny uploads.

One compose project serves the whole session (bringing it up takes a while on two cores);
the tests that break it (kills, a Redis wipe, scaling) leave it running again. Without an
engine (not root, no apt, dockerd refusing to start) every compose test skips with the reason.
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from harness import TEST_KEYS, ComposeProject
from preparation import EngineUnavailable, Preparation, Prepared
from uploads import Uploads, make_uploads

HERE = Path(__file__).parent


# `G4SPLAT_COMPOSE_TESTS=0` leaves them out (a machine where Docker must not be touched).
OPT_OUT = os.environ.get("G4SPLAT_COMPOSE_TESTS") == "0"
_preparation: Preparation | None = None


def _is_compose(item: pytest.Item) -> bool:
    return HERE in Path(str(item.fspath)).parents


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if OPT_OUT:
        skip = pytest.mark.skip(reason="compose tests left out: G4SPLAT_COMPOSE_TESTS=0")
        for item in items:
            if _is_compose(item):
                item.add_marker(skip)
        return
    # Last, so that the background set-up (pytest_collection_finish) overlaps everything else.
    items.sort(key=_is_compose)


def pytest_collection_finish(session: pytest.Session) -> None:
    global _preparation
    if OPT_OUT or _preparation is not None or not any(_is_compose(item) for item in session.items):
        return
    _preparation = Preparation(Path(tempfile.mkdtemp(prefix="g4-compose-engine-"))).start()


def pytest_sessionfinish(session: pytest.Session) -> None:
    if _preparation is not None:
        _preparation.close()


@pytest.fixture(scope="session")
def prepared() -> Prepared:
    """The engine, base image and images, made in the background since collection ended."""
    assert _preparation is not None, "compose tests were collected, so the set-up started"
    start = time.monotonic()
    try:
        prepared = _preparation.result()
    except EngineUnavailable as exc:
        print(f"\ncompose tests skipped: {exc}")
        pytest.skip(f"no Docker engine: {exc}")
    print(f"\ncompose: set-up {prepared.seconds} s, waited {time.monotonic() - start:.0f} s for it")
    return prepared


@pytest.fixture(scope="session")
def project(prepared: Prepared) -> Iterator[ComposeProject]:
    """The service of docker-compose.yml (+ the test override), up, alice's and bob's keys."""
    # The soak kills workers every few seconds: a job may need more attempts than the default 3.
    project = ComposeProject(prepared.engine, prepared.base_image, api_keys=TEST_KEYS, max_attempts=10)
    try:
        start = time.monotonic()
        project.up()
        project.wait_workers("reconstruct-worker", 1)
        project.wait_workers("inpaint-worker", 1)
        print(f"\ncompose: up {time.monotonic() - start:.0f} s")
        yield project
    except BaseException:
        print(project.logs())
        raise
    finally:
        project.close()


@pytest.fixture(scope="session")
def uploads(tmp_path_factory: pytest.TempPathFactory) -> Uploads:
    return make_uploads(tmp_path_factory.mktemp("uploads"))


@pytest.fixture(autouse=True)
def _show_logs_on_failure(request: pytest.FixtureRequest) -> Iterator[None]:
    yield
    report = getattr(request.node, "rep_call", None)
    if report is not None and report.failed and "project" in request.fixturenames:
        print(request.getfixturevalue("project").logs())

