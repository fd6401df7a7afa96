"""Fixtures for the rasterizer tests: the native build (once per module) and random seeds."""

from __future__ import annotations

import os
import secrets

import pytest

from g4splat.render import cpu_backend


@pytest.fixture(scope="module")
def cpu_ext():
    """The native extension, built (or loaded from the cache) once per test module."""
    return cpu_backend.load_extension()


@pytest.fixture
def seed() -> int:
    """A fresh random seed per test, printed so that a failure can be replayed.

    Set G4SPLAT_TEST_SEED to replay one.
    """
    value = int(os.environ.get("G4SPLAT_TEST_SEED") or secrets.randbits(31))
    print(f"random seed: {value} (replay with G4SPLAT_TEST_SEED={value})")
    return value
