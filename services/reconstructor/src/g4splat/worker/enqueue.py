"""Hand a job to the reconstruct workers; the caller has already written its record.

Each send also leaves a marker in Redis, ``g4splat:enqueued:<job_id>`` = the job's attempt
count at the time, expiring with the broker's visibility timeout. The reconciler reads it to
tell a job whose message is still somewhere in the broker from one whose message was lost (a
Redis restart, a worker killed mid-job), without reading the broker's internals.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import redis

from g4splat.worker.celery_app import RECONSTRUCT_QUEUE, RECONSTRUCT_TASK, make_celery

if TYPE_CHECKING:
    from g4splat.core.settings import Settings

MARKER_PREFIX = "g4splat:enqueued:"


def enqueue_reconstruction(settings: Settings, job_id: str, *, attempts: int = 0) -> None:
    """Send job `job_id` to queue `reconstruct`.

    The job record (status queued) must exist before this is called: the message carries only
    the id, and a lost message is harmless because the reconciler re-enqueues queued jobs from
    their records. Sending the same job twice is harmless too: the record's lease lets one
    attempt run at a time and a finished job is not run again.

    Args:
        settings: broker URL and visibility timeout.
        job_id: the job.
        attempts: the record's `attempts` now (0 for a new job); stored in the marker.
    Raises:
        kombu.exceptions.OperationalError, redis.exceptions.RedisError: Redis cannot be reached.
    """
    make_celery(settings).send_task(RECONSTRUCT_TASK, args=[job_id], queue=RECONSTRUCT_QUEUE)
    redis_client(settings.redis_url).set(marker_key(job_id), str(attempts), ex=int(settings.visibility_timeout_s))


def enqueued_attempts(settings: Settings, job_id: str) -> int | None:
    """The attempt count stored by the latest send of `job_id`, or None when no marker is left."""
    value = redis_client(settings.redis_url).get(marker_key(job_id))
    return None if value is None else int(value)


def marker_key(job_id: str) -> str:
    return f"{MARKER_PREFIX}{job_id}"


@functools.lru_cache(maxsize=8)
def redis_client(url: str) -> redis.Redis:
    """A client per URL, shared by the process (redis-py clients are thread-safe pools)."""
    return redis.Redis.from_url(url, socket_timeout=5.0, socket_connect_timeout=5.0, health_check_interval=30)
