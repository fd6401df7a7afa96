"""`g4splat worker reconstruct|inpaint`: run a Celery worker of the service (the inpaint worker is
the inpainter package's own, `g4splat-inpainter worker`)."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import TypeVar

from g4splat_shared.queues import celery_worker_argv

from g4splat.core.errors import UserError
from g4splat_inpainter.cli import add_worker_options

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

    inp = roles.add_parser("inpaint", help="answer inpaint requests on queues inpaint.<backend> (as g4splat-inpainter)")
    add_worker_options(inp)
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
    try:
        argv = celery_worker_argv(
            [RECONSTRUCT_QUEUE], "reconstruct", pool=args.pool, concurrency=args.concurrency, loglevel=args.loglevel
        )
    except ValueError as exc:
        raise UserError(str(exc), code="bad_concurrency") from exc
    app.worker_main(argv)
    return 0


def _run_inpaint(args: argparse.Namespace) -> int:
    from g4splat_inpainter.cli import WorkerSetupError, run_worker

    try:
        return run_worker(args)
    except WorkerSetupError as exc:
        raise UserError(str(exc), code=exc.code) from exc
