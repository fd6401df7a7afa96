"""`g4splat bench NAME ...`: benchmarks that print JSON to stdout."""

from __future__ import annotations

import argparse
import importlib
import pkgutil

from g4splat import bench


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("bench", help="run a benchmark and print JSON")
    names = parser.add_subparsers(dest="benchmark", required=True, metavar="BENCHMARK")
    for info in sorted(pkgutil.iter_modules(bench.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        importlib.import_module(f"{bench.__name__}.{info.name}").register(names)
