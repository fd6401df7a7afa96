"""Refuse a request whose declared Content-Length is over the limit before reading any of it.

FastAPI's own body limit (set on the routers) counts the bytes of a streamed body, but for a
declared length it answers with a plain-text 413; this middleware answers first, with the
API's JSON error body.
"""

from __future__ import annotations

from starlette.datastructures import Headers
from starlette.types import ASGIApp, Receive, Scope, Send

from g4splat.api.errors import error_response


class DeclaredLengthLimit:
    """ASGI middleware: 413 `upload_too_large` when Content-Length exceeds `max_bytes`."""

    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http":
            declared = Headers(scope=scope).get("content-length", "")
            if declared.isdigit() and int(declared) > self.max_bytes:
                response = error_response(
                    413, "upload_too_large", f"the request declares {declared} bytes, more than {self.max_bytes}"
                )
                await response(scope, receive, send)
                return
        await self.app(scope, receive, send)
