"""Asking an inpainter to complete novel views: in-process or through the inpaint queues."""

from g4splat.inpaint.client import (
    InpaintClient,
    InpaintFailed,
    InpaintOutput,
    InpaintTarget,
    InpaintTimeout,
    InpaintView,
    InProcessTransport,
    QueueTransport,
    in_process_client,
)

__all__ = [
    "InProcessTransport",
    "InpaintClient",
    "InpaintFailed",
    "InpaintOutput",
    "InpaintTarget",
    "InpaintTimeout",
    "InpaintView",
    "QueueTransport",
    "in_process_client",
]
