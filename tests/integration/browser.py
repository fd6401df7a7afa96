"""Debian's chromium driven by Playwright for the web app's tests, and pictures' pixel statistics."""

from __future__ import annotations

import io
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

# Software WebGL: headless chromium on a machine without a GPU draws through SwiftShader.
CHROMIUM_ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist", "--no-sandbox"]
SCREENSHOTS_ENV = "G4SPLAT_WEB_SCREENSHOTS"


def chromium_path() -> str:
    for name in ("chromium", "chromium-browser"):
        found = shutil.which(name)
        if found:
            return found
    pytest.skip("chromium is not installed (scripts/setup.sh installs Debian's chromium)")


def launch(playwright):
    return playwright.chromium.launch(executable_path=chromium_path(), args=CHROMIUM_ARGS)


def pixels(png: bytes) -> np.ndarray:
    """[H, W, 3] float RGB of a PNG screenshot."""
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.float64)


def pixel_std(png: bytes) -> float:
    """Standard deviation of the pixel values: a blank (single-colour) canvas has 0."""
    return float(pixels(png).std())


def mean_abs_difference(a: bytes, b: bytes) -> float:
    return float(np.abs(pixels(a) - pixels(b)).mean())


def screenshot_dir(tmp_path: Path) -> Path:
    """Where the pages' screenshots go: $G4SPLAT_WEB_SCREENSHOTS (docs/web for the README) or tmp_path."""
    folder = Path(os.environ.get(SCREENSHOTS_ENV) or tmp_path / "screenshots")
    folder.mkdir(parents=True, exist_ok=True)
    return folder
