"""Typed dependencies of the routes: settings, the store, Redis, the caller, the caller's job."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Annotated

import redis
from fastapi import Depends, Request
from fastapi.dependencies.models import Dependant
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from g4splat_shared.artifact_store import JobStore
from g4splat_shared.events import JobEvent, publish_event
from g4splat_shared.jobs import JobRecord

from g4splat.api.errors import ApiError
from g4splat.core.settings import LOCAL_OWNER, Settings, hash_api_key, is_loopback_host

log = logging.getLogger(__name__)

_bearer = HTTPBearer(auto_error=False, description="An API key: `Authorization: Bearer <key>`.")


@dataclass(frozen=True)
class Caller:
    """Who is calling: the owner of the presented key (or `local` on an open loopback server)."""

    owner: str


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_store(request: Request) -> JobStore:
    return request.app.state.store


def get_redis(request: Request) -> redis.Redis:
    return request.app.state.redis


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[JobStore, Depends(get_store)]
RedisDep = Annotated[redis.Redis, Depends(get_redis)]

_UNAUTHORIZED = {"WWW-Authenticate": "Bearer"}


def get_caller(
    request: Request,
    settings: SettingsDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> Caller:
    """The caller, from the bearer key; 401 without a valid one.

    With no keys configured the server only binds loopback (see `Settings`); requests are
    accepted as owner `local`, and refused from any other address in case the app was
    mounted some other way.
    """
    if not settings.api_keys:
        client = request.client.host if request.client else ""
        if not is_loopback_host(client):
            raise ApiError(401, "unauthorized", "this server has no API keys and only answers loopback", _UNAUTHORIZED)
        return Caller(owner=LOCAL_OWNER)
    if credentials is None:
        raise ApiError(401, "missing_api_key", "send an API key as 'Authorization: Bearer <key>'", _UNAUTHORIZED)
    owner = settings.owner_for_digest(hash_api_key(credentials.credentials))
    if owner is None:
        raise ApiError(401, "invalid_api_key", "the API key is not valid", _UNAUTHORIZED)
    return Caller(owner=owner)


CallerDep = Annotated[Caller, Depends(get_caller)]


def get_owned_job(job_id: str, caller: CallerDep, store: StoreDep) -> JobRecord:
    """The job `job_id` if the caller owns it; 404 otherwise (other owners' jobs do not exist)."""
    record = store.get(job_id)
    if record is None or record.owner != caller.owner:
        raise ApiError(404, "job_not_found", f"no job {job_id}")
    return record


OwnedJobDep = Annotated[JobRecord, Depends(get_owned_job)]


def _declared_query(dependant: Dependant) -> set[str]:
    names = {param.alias for param in dependant.query_params}
    for sub in dependant.dependencies:
        names |= _declared_query(sub)
    return names


def refuse_unknown_query(request: Request) -> None:
    """422 for a query parameter the route does not declare: a misspelt `limit` must not pass unseen."""
    route = request.scope.get("route")
    dependant = getattr(route, "dependant", None)
    if dependant is None or not getattr(route, "include_in_schema", True):
        return  # the web app's pages take whatever their links carry
    known = _declared_query(dependant)
    unknown = sorted(set(request.query_params) - known)
    if unknown:
        raise ApiError(422, "unknown_parameter", f"unknown query parameter(s): {', '.join(unknown)}")


def enqueue_job(settings: Settings, job_id: str) -> None:
    """Hand the job to the reconstruct workers (imported here: the worker side loads Celery)."""
    from g4splat.worker import enqueue

    enqueue.enqueue_reconstruction(settings, job_id)


def publish_quietly(client: redis.Redis, job_id: str, event: JobEvent) -> None:
    """Publish an event, logging instead of failing when Redis is down (events are best effort)."""
    try:
        publish_event(client, job_id, event)
    except redis.RedisError as exc:
        log.warning("could not publish %s event of job %s: %s", event.type.value, job_id, exc)
