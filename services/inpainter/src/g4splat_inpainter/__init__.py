"""G4Splat inpainting worker: completes unseen parts of novel views behind a Celery queue."""

__version__ = "0.1.0"
