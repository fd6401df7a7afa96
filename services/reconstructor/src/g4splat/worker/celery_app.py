"""The Celery application of the service, built from settings.

The delivery settings (at least once, acknowledged late) are the ones every G4Splat app shares
(`g4splat_shared.queues`); this app adds the reconstruct queue and its routing.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

from celery import Celery
from g4splat_shared.queues import celery_delivery_settings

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
    app.conf.update(celery_delivery_settings(visibility_timeout_s))
    app.conf.update(
        task_default_queue=RECONSTRUCT_QUEUE,
        task_routes={RECONSTRUCT_TASK: {"queue": RECONSTRUCT_QUEUE}},
        worker_cancel_long_running_tasks_on_connection_loss=False,
    )
    return app
