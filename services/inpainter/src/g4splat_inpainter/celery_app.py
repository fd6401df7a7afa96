"""The inpaint worker's Celery app: queues ``inpaint.<backend>``, models loaded once per process.

Run one worker process per GPU (concurrency 1): each process loads the models of the backends
it serves when it starts (`worker_process_init`) and keeps them for every request. Before the
worker starts, `preflight` checks every backend it is asked to serve (its package, libraries and
weights folder), so a deployment with missing or wrong weights fails at start with the message
of `weights check`, not at its first request.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from functools import partial

from celery import Celery
from celery.signals import worker_process_init
from g4splat_shared.enums import InpainterBackend
from g4splat_shared.inpaint_protocol import INPAINT_TASK, inpaint_queue
from g4splat_shared.queues import celery_delivery_settings

from g4splat_inpainter.backends import (
    DIFFUSION_PACKAGES,
    BackendUnavailable,
    checked_weights_folder,
    create_backend,
    load_backend,
)
from g4splat_inpainter.handler import BackendPool, handle_request
from g4splat_inpainter.settings import InpainterSettings
from g4splat_inpainter.weights import check_weights

log = logging.getLogger(__name__)

_pool: BackendPool | None = None


def make_inpaint_celery(settings: InpainterSettings) -> Celery:
    """The app serving `settings.inpaint_backends`, with the task `g4splat.inpaint` registered."""
    app = Celery("g4splat_inpainter", broker=settings.redis_url, set_as_current=False)
    app.conf.update(celery_delivery_settings(settings.visibility_timeout_s))

    @app.task(name=INPAINT_TASK)
    def inpaint(request_ref: str) -> str:
        result = handle_request(settings.artifact_root, request_ref, _process_pool(settings))
        return result.request_id

    def preload(**_: object) -> None:
        _preload(settings)

    worker_process_init.connect(preload, weak=False)
    return app


def queues_for(backends: Sequence[InpainterBackend]) -> list[str]:
    return [inpaint_queue(backend) for backend in backends]


def preflight(settings: InpainterSettings) -> list[str]:
    """Why each backend of `settings.inpaint_backends` cannot be served, if it cannot (empty: all can).

    Weight-free backends are loaded (cheap); diffusion backends get their package imported and
    their weights folder validated by the backend's `check_weights`, without loading the model
    (that happens once in each worker process).
    """
    problems = []
    for backend in settings.inpaint_backends:
        try:
            if backend in DIFFUSION_PACKAGES:
                create_backend(backend)
                checked_weights_folder(backend, settings.weights_dir, partial(check_weights, backend))
            else:
                load_backend(backend, settings.weights_dir, settings.runtime())
        except BackendUnavailable as exc:
            problems.append(str(exc))
    return problems


def _process_pool(settings: InpainterSettings) -> BackendPool:
    global _pool
    if _pool is None:
        _pool = BackendPool(settings.weights_dir, settings.runtime())
    return _pool


def _preload(settings: InpainterSettings) -> None:
    pool = _process_pool(settings)
    for backend in settings.inpaint_backends:
        try:
            pool.get(backend)
        except BackendUnavailable as exc:
            # `preflight` passed, so this is a failure of the load itself (e.g. out of GPU memory):
            # requests for it are answered with this refusal; the worker keeps serving the others.
            log.error("inpainter %s unavailable: %s", backend.value, exc)
