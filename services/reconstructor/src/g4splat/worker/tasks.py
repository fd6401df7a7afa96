"""The reconstruct worker's Celery task: a thin wrapper, ids in, outcome out."""

from __future__ import annotations

import logging

from celery import Celery

from g4splat.core.settings import Settings
from g4splat.worker.celery_app import RECONSTRUCT_QUEUE, RECONSTRUCT_TASK
from g4splat.worker.runtime import run_job_for

log = logging.getLogger(__name__)


def register_tasks(app: Celery, settings: Settings) -> None:
    """Register `g4splat.reconstruct` on `app`, bound to `settings`."""

    @app.task(
        name=RECONSTRUCT_TASK, queue=RECONSTRUCT_QUEUE, acks_late=True, reject_on_worker_lost=True, ignore_result=True
    )
    def reconstruct(job_id: str) -> str:
        """Run (or resume, or skip) job `job_id`; the job record holds the result."""
        result = run_job_for(settings, job_id)
        # One line per delivery, for operators (and scripts/load_check.py's duplicate count).
        log.info("job %s: %s (attempt %s)", job_id, result.outcome.value, result.attempt)
        return result.outcome.value
