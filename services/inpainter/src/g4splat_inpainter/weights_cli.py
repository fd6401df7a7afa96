"""`weights check|tiny`: validate a diffusion backend's weights folder, or write a tiny one.

The reconstructor's `g4splat weights` delegates here; `python -m g4splat_inpainter.weights_cli`
runs it alone (on an inpaint worker's image, where the reconstructor is not installed).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from g4splat_shared.enums import InpainterBackend

from g4splat_inpainter.backends import BackendUnavailable
from g4splat_inpainter.weights import WEIGHTED_BACKENDS, backend_folder, check_weights, write_tiny_weights

EXIT_PROBLEMS = 1
EXIT_UNAVAILABLE = 3


def register(subparsers: argparse._SubParsersAction, prog: str = "g4splat") -> None:
    names = [b.value for b in WEIGHTED_BACKENDS]
    parser = subparsers.add_parser(
        "weights",
        help="check a diffusion backend's weights folder, or write a tiny random one",
        description="Weights of the diffusion inpainters. A deployment keeps them under its weights folder "
        "(G4SPLAT_WEIGHTS_DIR) as <backend>/.",
    )
    actions = parser.add_subparsers(dest="weights_action", required=True, metavar="ACTION")
    check = actions.add_parser(
        "check",
        help="validate a folder against the backend's published layout, keys and shapes",
        description="Print every problem of DIR (missing files, missing, unexpected or misshapen tensors); "
        "exit 1 if there is any. DIR may be the backend's folder or the weights folder holding <backend>/.",
    )
    check.add_argument("--backend", required=True, choices=names)
    check.add_argument("folder", type=Path, metavar="DIR")
    check.set_defaults(func=lambda args: run_check(args.backend, args.folder, prog))
    tiny = actions.add_parser(
        "tiny",
        help="write a tiny random model in the backend's published layout (smoke tests, CI)",
        description="Write OUT/<backend>/, a small random model that loads like the published weights: "
        f"`{prog} run --weights-dir OUT --inpainter <backend>` then runs the whole path end to end.",
    )
    tiny.add_argument("--backend", required=True, choices=names)
    tiny.add_argument("--out", required=True, type=Path, metavar="OUT")
    tiny.add_argument("--seed", type=int, default=0, help="seed of the random weights (default 0)")
    tiny.set_defaults(func=lambda args: run_tiny(args.backend, args.out, args.seed, prog))


def run_check(backend: str, folder: Path, prog: str = "g4splat") -> int:
    target = backend_folder(folder, backend)
    try:
        problems = check_weights(backend, target)
    except BackendUnavailable as exc:
        print(f"{prog} weights check: {exc}", file=sys.stderr)
        return EXIT_UNAVAILABLE
    if problems:
        print(f"{prog} weights check: {len(problems)} problem(s) in {target} as {backend} weights:", file=sys.stderr)
        for problem in problems:
            print(f"  {problem}", file=sys.stderr)
        return EXIT_PROBLEMS
    print(f"{prog} weights check: {target} holds valid {backend} weights")
    return 0


def run_tiny(backend: str, out: Path, seed: int = 0, prog: str = "g4splat") -> int:
    folder = Path(out) / InpainterBackend(backend).value
    try:
        write_tiny_weights(backend, folder, seed=seed)
    except BackendUnavailable as exc:
        print(f"{prog} weights tiny: {exc}", file=sys.stderr)
        return EXIT_UNAVAILABLE
    print(f"{prog} weights tiny: wrote a tiny random {backend} model to {folder}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="g4splat-inpainter")
    register(parser.add_subparsers(dest="command", required=True, metavar="COMMAND"), prog="g4splat-inpainter")
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
