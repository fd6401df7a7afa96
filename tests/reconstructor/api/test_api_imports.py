"""Importing the API app stays light: no torch, Open3D, pycolmap or diffusers."""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = ("torch", "open3d", "pycolmap", "diffusers")


def test_importing_the_app_loads_no_heavy_module():
    code = (
        "import json, sys\n"
        "import g4splat.api.app, g4splat.api.uploads, g4splat.commands.serve\n"
        "import g4splat_shared.jobs, g4splat_shared.artifact_store, g4splat_shared.events\n"
        f"print(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []
