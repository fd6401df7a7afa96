"""Shared output of benchmarks: one JSON document on stdout with the machine it ran on."""

from __future__ import annotations

import json
import os
import platform
import sys
from pathlib import Path
from typing import Any


def machine() -> dict[str, Any]:
    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
    }


def emit(benchmark: str, results: Any, *, out: Path | None = None, **extra: Any) -> None:
    """Print the benchmark's JSON document to stdout, and also write it to `out` when given."""
    doc = {"benchmark": benchmark, "machine": machine(), **extra, "results": results}
    text = json.dumps(doc, indent=2) + "\n"
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)
    sys.stdout.write(text)
    sys.stdout.flush()
