"""The Celery application of the service, built from settings.

Delivery is at least once: a task is acknowledged only after it returns (`task_acks_late`),
a worker takes one message at a time (`worker_prefetch_multiplier=1`), and a message whose
worker process died is handed back to the broker (`task_reject_on_worker_lost`). Redis
re-delivers an unacknowledged message after the visibility timeout even while its worker still
runs it, so the timeout is set above the longest job and the job record's lease absorbs the
duplicates that remain.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

from celery import Celery

if TYPE_CHECKING:
    from g4splat.core.settings import Settings

RECONSTRUCT_QUEUE = "reconstruct"
RECONSTRUCT_TASK = "g4splat.reconstruct"


def make_celery(settings: Settings) -> Celery:
    """The Celery app for `settings` (one per broker URL and timeout, cached per process)."""
    return celery_for(settings.redis_url, int(settings.visibility_timeout_s))


@functools.lru_cache(maxsize=8)
def celery_for(broker_url: str, visibility_timeout_s: int) -> Celery:
    """The producer-and-worker app for one broker; `make_celery` for callers holding settings."""
    app = Celery("g4splat", broker=broker_url, set_as_current=False)
    app.conf.update(
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        worker_prefetch_multiplier=1,
        task_ignore_result=True,
        task_default_queue=RECONSTRUCT_QUEUE,
        task_routes={RECONSTRUCT_TASK: {"queue": RECONSTRUCT_QUEUE}},
        task_serializer="json",
        accept_content=["json"],
        broker_transport_options={"visibility_timeout": visibility_timeout_s},
        broker_connection_retry_on_startup=True,
        worker_cancel_long_running_tasks_on_connection_loss=False,
    )
    return app
