"""`g4splat-inpainter worker`: the inpaint worker's own entry point (`g4splat worker inpaint`
runs the same function)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from g4splat_shared.enums import InpainterBackend
from g4splat_shared.queues import celery_worker_argv


class WorkerSetupError(Exception):
    """The worker cannot start: bad options or settings. `code` names the problem."""

    def __init__(self, message: str, code: str) -> None:
        super().__init__(message)
        self.code = code


def add_worker_options(parser: argparse.ArgumentParser) -> None:
    """The options of an inpaint worker (shared with `g4splat worker inpaint`)."""
    parser.add_argument(
        "--backend",
        action="append",
        choices=[b.value for b in InpainterBackend],
        help="a backend to serve (repeatable); default: $G4SPLAT_INPAINT_BACKENDS or opencv",
    )
    parser.add_argument(
        "--pool",
        choices=["prefork", "solo"],
        default="prefork",
        help="prefork: requests run in child processes (a crashed one does not take the worker down); "
        "solo: in the worker process itself",
    )
    parser.add_argument("--concurrency", type=int, default=1, help="child processes (prefork); one per GPU")
    parser.add_argument("--loglevel", default="INFO")


def run_worker(args: argparse.Namespace) -> int:
    """Serve the inpaint queues of the configured (or `args.backend`) backends until stopped.

    Raises:
        WorkerSetupError: invalid G4SPLAT_* settings or options, or a backend that cannot load
            here (checked before the worker starts).
    """
    from pydantic import ValidationError

    from g4splat_inpainter.celery_app import make_inpaint_celery, preflight, queues_for
    from g4splat_inpainter.settings import InpainterSettings

    try:
        settings = InpainterSettings()
    except ValidationError as exc:
        problems = "; ".join(f"{'.'.join(map(str, e['loc'])) or 'settings'}: {e['msg']}" for e in exc.errors())
        raise WorkerSetupError(f"invalid G4SPLAT_* settings: {problems}", code="bad_settings") from exc
    if args.backend:
        settings = settings.model_copy(update={"inpaint_backends": [InpainterBackend(b) for b in args.backend]})
    problems = preflight(settings)
    if problems:
        raise WorkerSetupError(
            "the inpaint worker cannot serve what it was asked to:\n" + "\n".join(problems), code="backend_unavailable"
        )
    try:
        argv = celery_worker_argv(
            queues_for(settings.inpaint_backends),
            "inpaint",
            pool=args.pool,
            concurrency=args.concurrency,
            loglevel=args.loglevel,
        )
    except ValueError as exc:
        raise WorkerSetupError(str(exc), code="bad_concurrency") from exc
    make_inpaint_celery(settings).worker_main(argv)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="g4splat-inpainter", description="The G4Splat inpaint worker.")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    worker = commands.add_parser("worker", help="answer inpaint requests on queues inpaint.<backend>")
    add_worker_options(worker)
    args = parser.parse_args(argv)
    try:
        return run_worker(args)
    except WorkerSetupError as exc:
        print(f"g4splat-inpainter: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
