"""`g4splat serve [--host H] [--port P]`: run the REST API with uvicorn."""

from __future__ import annotations

import argparse

from pydantic import ValidationError

from g4splat.core.errors import UserError
from g4splat.core.settings import Settings


def _settings(host: str | None, port: int | None) -> Settings:
    overrides = {k: v for k, v in (("host", host), ("port", port)) if v is not None}
    try:
        return Settings(**overrides)
    except ValidationError as exc:
        reasons = "; ".join(str(e["msg"]).removeprefix("Value error, ") for e in exc.errors())
        raise UserError(f"cannot serve: {reasons}", code="unsafe_settings") from None


def run(args: argparse.Namespace) -> int:
    settings = _settings(args.host, args.port)
    import uvicorn

    from g4splat.api.app import create_app

    uvicorn.run(create_app(settings), host=settings.host, port=settings.port, log_level=args.log_level)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "serve",
        help="run the REST API",
        description="Serve the REST API. Settings come from G4SPLAT_* variables; without "
        "G4SPLAT_API_KEYS only a loopback address may be bound.",
    )
    parser.add_argument("--host", default=None, help="address to bind (default: G4SPLAT_HOST or 127.0.0.1)")
    parser.add_argument("--port", type=int, default=None, help="port (default: G4SPLAT_PORT or 8000)")
    parser.add_argument("--log-level", default="info", choices=["critical", "error", "warning", "info", "debug"])
    parser.set_defaults(func=run)
