"""Importing the shared package must not pull in the heavy libraries the services use."""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = ("torch", "open3d", "pycolmap", "diffusers", "cv2", "transformers")

PROBE = f"""
import importlib, json, pkgutil, sys
import g4splat_shared, g4splat_shared.camera, g4splat_shared.scene_io
names = [m.name for m in pkgutil.walk_packages(g4splat_shared.__path__, "g4splat_shared.")]
for name in names:
    importlib.import_module(name)
print(json.dumps({{"modules": names, "heavy": [h for h in {HEAVY!r} if h in sys.modules]}}))
"""


def test_no_heavy_module_is_loaded() -> None:
    result = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                            timeout=120, check=True)
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert "g4splat_shared.scene_io.undistort" in report["modules"]
    assert "g4splat_shared.scene_io.colmap" in report["modules"]
    assert report["heavy"] == []
