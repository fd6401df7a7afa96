"""The job runner: stages, checkpoints, progress, cancellation, the manifest."""
