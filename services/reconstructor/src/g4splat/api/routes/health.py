"""`/healthz` (the process answers) and `/readyz` (its dependencies answer)."""

from __future__ import annotations

import redis
from fastapi import APIRouter
from fastapi.responses import JSONResponse

from g4splat.api.deps import RedisDep, StoreDep
from g4splat.api.schemas import HealthPublic, ReadinessPublic

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=HealthPublic, operation_id="healthz", summary="Liveness")
def healthz() -> HealthPublic:
    return HealthPublic()


@router.get(
    "/readyz",
    response_model=ReadinessPublic,
    operation_id="readyz",
    summary="Readiness",
    responses={503: {"model": ReadinessPublic, "description": "Redis or the artifact store does not answer."}},
)
def readyz(store: StoreDep, redis_client: RedisDep) -> ReadinessPublic | JSONResponse:
    """200 when Redis answers PING and the artifact store is writable, 503 otherwise."""
    try:
        redis_ok = bool(redis_client.ping())
    except redis.RedisError:
        redis_ok = False
    store_ok = store.ping()
    ready = ReadinessPublic(status="ready" if redis_ok and store_ok else "unavailable", redis=redis_ok, artifact_store=store_ok)
    if ready.status == "ready":
        return ready
    return JSONResponse(ready.model_dump(), status_code=503)
