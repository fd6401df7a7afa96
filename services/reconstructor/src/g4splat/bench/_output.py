"""Shared output of benchmarks: one JSON document on stdout with the machine it ran on."""

from __future__ import annotations

import json
import os
import platform
import sys
from typing import Any


def machine() -> dict[str, Any]:
    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
    }


def emit(benchmark: str, results: Any, **extra: Any) -> None:
    doc = {"benchmark": benchmark, "machine": machine(), **extra, "results": results}
    json.dump(doc, sys.stdout, indent=2)
    sys.stdout.write("\n")
    sys.stdout.flush()
