"""The Celery settings both services' apps share: how a message is delivered and acknowledged.

Delivery is at least once: a task is acknowledged only after it returns (`task_acks_late`),
a worker takes one message at a time (`worker_prefetch_multiplier=1`), and a message whose
worker process died is handed back to the broker (`task_reject_on_worker_lost`). Redis
re-delivers an unacknowledged message after the visibility timeout even while its worker still
runs it, so the timeout is set above the longest job, and the job record's lease (reconstruct)
or the stored result (inpaint) absorbs the duplicates that remain.

Plain settings only: importing this module loads no Celery.
"""

from __future__ import annotations

from typing import Any


def celery_delivery_settings(visibility_timeout_s: int) -> dict[str, Any]:
    """The `app.conf` entries every G4Splat Celery app (producer or worker) sets."""
    return {
        "task_acks_late": True,
        "task_reject_on_worker_lost": True,
        "worker_prefetch_multiplier": 1,
        "task_ignore_result": True,
        "task_serializer": "json",
        "accept_content": ["json"],
        "broker_transport_options": {"visibility_timeout": int(visibility_timeout_s)},
        "broker_connection_retry_on_startup": True,
    }


def celery_worker_argv(queues: list[str], name: str, *, pool: str, concurrency: int, loglevel: str) -> list[str]:
    """The `celery worker` arguments of a G4Splat worker serving `queues` as `name@<host>`.

    Raises:
        ValueError: `concurrency` below 1.
    """
    if concurrency < 1:
        raise ValueError(f"--concurrency must be at least 1, got {concurrency}")
    return [
        "worker",
        "--queues",
        ",".join(queues),
        "--hostname",
        f"{name}@%h",
        "--pool",
        pool,
        "--concurrency",
        str(concurrency),
        "--loglevel",
        loglevel,
        "--without-gossip",
        "--without-mingle",
    ]
