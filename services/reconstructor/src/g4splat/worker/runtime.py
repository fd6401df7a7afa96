"""The worker's pieces built from settings: store, runner config, events, inpaint client."""

from __future__ import annotations

from g4splat_shared.artifact_store import JobStore
from g4splat_shared.jobs import JobRecord

from g4splat.core.settings import InpaintTransportKind, Settings
from g4splat.inpaint.client import InpaintClient, InProcessTransport, QueueTransport
from g4splat.worker.enqueue import enqueue_reconstruction, enqueued_attempts, redis_client
from g4splat.worker.job_runner import RunnerConfig, RunOutcome, run_job
from g4splat.worker.live_events import RedisEventPublisher
from g4splat.worker.reconciler import ReconcileReport, reconcile_once


def runner_config(settings: Settings) -> RunnerConfig:
    return RunnerConfig(lease_ttl_s=settings.lease_ttl_s, max_attempts=settings.max_attempts)


def inpaint_client_for(settings: Settings, record: JobRecord) -> InpaintClient:
    """The client a job's stages use: requests filed under the job's id in the store."""
    if settings.inpaint_transport is InpaintTransportKind.IN_PROCESS:
        transport = InProcessTransport(settings.weights_dir)
    else:
        transport = QueueTransport(
            settings.artifact_root,
            settings.redis_url,
            timeout_s=settings.inpaint_timeout_s,
            visibility_timeout_s=settings.visibility_timeout_s,
        )
    return InpaintClient(transport, job_id=record.id)


def ingest_limits(settings: Settings) -> dict[str, int | float]:
    """The ingest section's input limits of a served job: the API's upload limits, so that the
    worker never refuses an input the API accepted."""
    limits = settings.upload_limits()
    return {name: getattr(limits, name) for name in ("max_files", "max_file_bytes", "max_image_pixels", "max_zip_ratio")}


def run_job_for(settings: Settings, job_id: str) -> RunOutcome:
    """One delivery of job `job_id`, with the real pipeline."""
    from g4splat.methods.reconstruct import run_reconstruction

    return run_job(
        JobStore(settings.artifact_root),
        job_id,
        config=runner_config(settings),
        pipeline=run_reconstruction,
        events=RedisEventPublisher(redis_client(settings.redis_url)),
        pipeline_options=lambda record: {
            "inpaint_client": inpaint_client_for(settings, record),
            "weights_dir": settings.configured_weights_dir(),
            "overrides": {"ingest": ingest_limits(settings)},
        },
    )


def reconcile_for(settings: Settings) -> ReconcileReport:
    """One reconciler pass over the store of `settings`."""
    return reconcile_once(
        JobStore(settings.artifact_root),
        max_attempts=settings.max_attempts,
        grace_s=settings.reconcile_grace_s,
        marker=lambda job_id: enqueued_attempts(settings, job_id),
        enqueue=lambda job_id, attempts: enqueue_reconstruction(settings, job_id, attempts=attempts),
    )


