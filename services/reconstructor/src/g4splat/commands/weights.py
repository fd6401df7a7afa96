"""`g4splat weights check|tiny`: the inpainter's weights tooling (`g4splat_inpainter.weights_cli`)."""

from __future__ import annotations

import argparse

from g4splat.core.errors import UserError


def register(subparsers: argparse._SubParsersAction) -> None:
    try:
        from g4splat_inpainter.weights_cli import register as register_weights
    except ImportError:
        parser = subparsers.add_parser("weights", help="diffusion inpainter weights (needs the inpainter package)")
        parser.add_argument("rest", nargs=argparse.REMAINDER)
        parser.set_defaults(func=_missing)
        return
    register_weights(subparsers)


def _missing(args: argparse.Namespace) -> int:
    raise UserError(
        "`g4splat weights` needs the inpainter package: pip install -e services/inpainter", code="missing_package"
    )
