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
    current_inpaint_client,
    using_inpaint_client,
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
    "current_inpaint_client",
    "using_inpaint_client",
]
