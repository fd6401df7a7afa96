"""The reconstruct worker: Celery app, thin tasks, the job runner and the reconciler."""
