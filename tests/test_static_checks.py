"""Lint and types in every `make test`: ruff over the three distributions and the tests
(ruff.toml), mypy strict over the contracts other code builds on (mypy.ini: g4splat_shared and
g4splat.job)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINTED = ("shared", "services", "tests", "scripts")
TYPED_PACKAGES = ("g4splat_shared", "g4splat.job")


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", *args], cwd=ROOT, capture_output=True, text=True, timeout=600)


def test_ruff_finds_nothing() -> None:
    done = _run("ruff", "check", "--no-cache", *LINTED)
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-2000:]


@pytest.mark.slow
def test_mypy_strict_on_shared_and_job() -> None:
    packages = [arg for name in TYPED_PACKAGES for arg in ("-p", name)]
    done = _run("mypy", "--no-incremental", "--config-file", "mypy.ini", *packages)
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-2000:]
    assert "Success" in done.stdout
