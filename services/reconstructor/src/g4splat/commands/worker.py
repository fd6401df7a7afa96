"""`g4splat worker reconstruct|inpaint`: run a Celery worker of the service."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import TypeVar

from g4splat_shared.enums import InpainterBackend

from g4splat.errors import UserError

T = TypeVar("T")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("worker", help="run a reconstruct or inpaint worker (Celery)")
    roles = parser.add_subparsers(dest="role", required=True, metavar="ROLE")

    rec = roles.add_parser("reconstruct", help="run jobs from queue 'reconstruct'; reconciles the store")
    _common(rec, default_concurrency=1)
    rec.add_argument(
        "--threads",
        type=int,
        help="CPU threads per job (default: $G4SPLAT_WORKER_THREADS, else usable cores // --concurrency, "
        "so jobs do not contend)",
    )
    rec.set_defaults(func=_run_reconstruct)

    inp = roles.add_parser("inpaint", help="answer inpaint requests on queues inpaint.<backend>")
    inp.add_argument(
        "--backend",
        action="append",
        choices=[b.value for b in InpainterBackend],
        help="a backend to serve (repeatable); default: $G4SPLAT_INPAINT_BACKENDS or opencv",
    )
    _common(inp, default_concurrency=1)
    inp.set_defaults(func=_run_inpaint)


def _common(parser: argparse.ArgumentParser, default_concurrency: int) -> None:
    parser.add_argument(
        "--pool",
        choices=["prefork", "solo"],
        default="prefork",
        help="prefork: jobs run in child processes (a crashed job does not take the worker down); "
        "solo: in the worker process itself",
    )
    parser.add_argument("--concurrency", type=int, default=default_concurrency, help="child processes (prefork)")
    parser.add_argument("--loglevel", default="INFO")


def _celery_argv(queues: list[str], name: str, args: argparse.Namespace) -> list[str]:
    if args.concurrency < 1:
        raise UserError(f"--concurrency must be at least 1, got {args.concurrency}", code="bad_concurrency")
    return [
        "worker",
        "--queues",
        ",".join(queues),
        "--hostname",
        f"{name}@%h",
        "--pool",
        args.pool,
        "--concurrency",
        str(args.concurrency),
        "--loglevel",
        args.loglevel,
        "--without-gossip",
        "--without-mingle",
    ]


def _settings(load: Callable[[], T]) -> T:
    from pydantic import ValidationError

    try:
        return load()
    except ValidationError as exc:
        problems = "; ".join(f"{'.'.join(map(str, e['loc'])) or 'settings'}: {e['msg']}" for e in exc.errors())
        raise UserError(f"invalid G4SPLAT_* settings: {problems}", code="bad_settings") from exc


def _run_reconstruct(args: argparse.Namespace) -> int:
    from celery.signals import worker_process_init, worker_ready, worker_shutdown

    from g4splat.core.cpu_threads import apply_thread_budget, threads_per_job, usable_cpu_count
    from g4splat.core.settings import get_settings
    from g4splat.worker.celery_app import RECONSTRUCT_QUEUE, make_celery
    from g4splat.worker.reconciler import ReconcilerThread
    from g4splat.worker.runtime import reconcile_for
    from g4splat.worker.tasks import register_tasks

    settings = _settings(get_settings)
    try:
        jobs_at_once = 1 if args.pool == "solo" else max(args.concurrency, 1)
        requested = args.threads if args.threads is not None else settings.worker_threads
        threads = threads_per_job(usable_cpu_count(), jobs_at_once, requested)
    except ValueError as exc:
        raise UserError(str(exc), code="bad_threads") from exc
    # Set here for the solo pool and for the environment prefork children inherit; set again in
    # each child, whose torch may already hold a pool sized before the fork.
    apply_thread_budget(threads)
    worker_process_init.connect(lambda **_: apply_thread_budget(threads), weak=False)
    app = make_celery(settings)
    register_tasks(app, settings)
    reconciler = ReconcilerThread(lambda: reconcile_for(settings), settings.reconcile_interval_s)
    # Started once the pool is up, in the main process only: prefork children must not inherit it.
    worker_ready.connect(lambda **_: reconciler.start(), weak=False)
    worker_shutdown.connect(lambda **_: reconciler.stop(), weak=False)
    app.worker_main(_celery_argv([RECONSTRUCT_QUEUE], "reconstruct", args))
    return 0


def _run_inpaint(args: argparse.Namespace) -> int:
    try:
        from g4splat_inpainter.celery_app import make_inpaint_celery, preflight, queues_for
        from g4splat_inpainter.settings import InpainterSettings
    except ImportError as exc:
        raise UserError(
            "the inpaint worker needs the inpainter package: pip install -e services/inpainter",
            code="missing_package",
        ) from exc

    settings = _settings(InpainterSettings)
    if args.backend:
        settings = settings.model_copy(update={"inpaint_backends": [InpainterBackend(b) for b in args.backend]})
    problems = preflight(settings)
    if problems:
        raise UserError(
            "the inpaint worker cannot serve what it was asked to:\n" + "\n".join(problems), code="backend_unavailable"
        )
    app = make_inpaint_celery(settings)
    app.worker_main(_celery_argv(queues_for(settings.inpaint_backends), "inpaint", args))
    return 0
