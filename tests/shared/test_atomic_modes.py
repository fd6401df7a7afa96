"""Atomically written files get the mode a plain open() would give them, not mkstemp's 0600."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

WRITE = "import sys; from g4splat_shared.atomic import atomic_write_bytes; atomic_write_bytes(sys.argv[1], b'x')"


@pytest.mark.parametrize(("umask", "mode"), [(0o022, 0o644), (0o027, 0o640), (0o077, 0o600)])
def test_an_atomic_write_follows_the_umask(tmp_path: Path, umask: int, mode: int):
    target = tmp_path / "nested" / "weights.safetensors"
    subprocess.run([sys.executable, "-c", WRITE, str(target)], check=True, preexec_fn=lambda: os.umask(umask))
    assert target.read_bytes() == b"x"
    assert target.stat().st_mode & 0o777 == mode
    assert not [p for p in target.parent.iterdir() if p.name.startswith(".")], "no temporary file left behind"
