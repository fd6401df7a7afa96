"""Publishing job events to Redis, best effort: a Redis outage must never fail a job."""

from __future__ import annotations

import logging

import redis
from g4splat_shared.events import JobEvent, publish_event

log = logging.getLogger(__name__)


class RedisEventPublisher:
    """Appends events to the job's Redis stream; drops them (with a log line) when Redis is down."""

    def __init__(self, client: redis.Redis) -> None:
        self.client = client

    def publish(self, job_id: str, event: JobEvent) -> None:
        try:
            publish_event(self.client, job_id, event)
        except redis.RedisError as exc:
            log.info("event for job %s dropped (Redis unavailable: %s)", job_id, exc)

