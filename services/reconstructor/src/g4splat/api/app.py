"""The FastAPI application: `create_app(settings)`.

Run it with `g4splat serve`, or `uvicorn --factory g4splat.api.app:create_app`. Importing this
module loads no torch, Open3D, pycolmap or diffusers (a test checks it).
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

import redis
from fastapi import Depends, FastAPI
from g4splat_shared.artifact_store import JobStore

from g4splat import __version__
from g4splat.api.deps import refuse_unknown_query
from g4splat.api.errors import install_error_handlers
from g4splat.api.limits import DeclaredLengthLimit
from g4splat.api.routes import artifacts, events, health, jobs, options, views
from g4splat.api.routes.web import install_web_app
from g4splat.core.settings import Settings, get_settings

# Room for multipart headers and option fields on top of the files' own bytes.
_MULTIPART_SLACK_BYTES = 1 << 20
_PART_HEADER_BYTES = 1024


def create_app(settings: Settings | None = None) -> FastAPI:
    """The API over the artifact store and Redis named in `settings` (default: the environment)."""
    settings = settings or get_settings()
    client = redis.Redis.from_url(
        settings.redis_url,
        socket_connect_timeout=settings.redis_timeout_s,
        # A blocking events read waits `events_block_ms` before Redis answers.
        socket_timeout=settings.redis_timeout_s + settings.events_block_ms / 1000.0,
    )

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        yield
        client.close()

    app = FastAPI(
        title="G4Splat",
        version=__version__,
        description="Sparse-view indoor reconstruction (mesh + 2D Gaussian surfels) from a few photos.",
        lifespan=lifespan,
        dependencies=[Depends(refuse_unknown_query)],
    )
    app.state.settings = settings
    app.state.store = JobStore(settings.artifact_root)
    app.state.redis = client
    install_error_handlers(app)

    max_body = settings.max_total_bytes + _MULTIPART_SLACK_BYTES + settings.max_files * _PART_HEADER_BYTES
    # The parser's own file cap: above it the parser answers 400 before the route runs; up to
    # it, the route's check answers 413 too_many_files.
    form_limits = {"max_files": 2 * settings.max_files + 1}
    app.include_router(jobs.router, max_body_size=max_body, form_limits=form_limits)
    app.include_router(events.router)
    app.include_router(artifacts.router)
    app.include_router(views.router)
    app.include_router(options.router)
    app.include_router(health.router)
    install_web_app(app)
    app.add_middleware(DeclaredLengthLimit, max_bytes=max_body)
    if not settings.api_keys:
        _document_open_access(app)
    return app


def _document_open_access(app: FastAPI) -> None:
    """Without API keys no route asks for one (loopback only): the schema names no security."""
    generate = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = generate()
            for operations in schema.get("paths", {}).values():
                for operation in operations.values():
                    operation.pop("security", None)
            schema.get("components", {}).pop("securitySchemes", None)
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
