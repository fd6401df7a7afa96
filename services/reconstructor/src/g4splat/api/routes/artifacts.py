"""`/v1/jobs/{id}/artifacts/{name}`: downloads with ETag, Range and If-None-Match."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Header, Path, Response
from fastapi.responses import FileResponse
from g4splat_shared.artifact_store import ARTIFACT_NAMES

from g4splat.api.deps import OwnedJobDep, StoreDep
from g4splat.api.errors import ApiError
from g4splat.api.schemas import error_responses

router = APIRouter(prefix="/v1/jobs", tags=["artifacts"])

_MEDIA_TYPES = {
    ".glb": "model/gltf-binary",
    ".ply": "application/octet-stream",
    ".obj": "model/obj",
    ".json": "application/json",
    ".html": "text/html; charset=utf-8",
    ".zip": "application/zip",
}


# What a download may be, for the schema: a client learns each file's type from the table above.
_DOWNLOAD_CONTENT = {media.split(";")[0]: {"schema": {"type": "string", "format": "binary"}}
                     for media in dict.fromkeys(_MEDIA_TYPES.values())}
_DOWNLOAD_CONTENT.setdefault("application/octet-stream", {"schema": {"type": "string", "format": "binary"}})


def _etag_matches(if_none_match: str, etag: str) -> bool:
    tags = [t.strip().removeprefix("W/") for t in if_none_match.split(",")]
    return "*" in tags or etag in tags


@router.get(
    "/{job_id}/artifacts/{name}",
    response_class=FileResponse,
    response_model=None,
    operation_id="get_job_artifact",
    summary="Download an artifact",
    responses={
        200: {"description": "The file, typed by its extension.", "content": _DOWNLOAD_CONTENT},
        206: {"description": "The requested byte range (several: multipart/byteranges).",
              "content": {**_DOWNLOAD_CONTENT, "multipart/byteranges": {"schema": {"type": "string", "format": "binary"}}}},
        304: {"description": "The client's copy (If-None-Match) is current."},
        416: {"description": "The Range lies outside the file."},
        **error_responses(401, 404),
    },
)
def get_job_artifact(
    job: OwnedJobDep,
    store: StoreDep,
    name: Annotated[str, Path(description=f"One of: {', '.join(ARTIFACT_NAMES)}.")],
    if_none_match: Annotated[str | None, Header(description="ETag(s) of a cached copy.")] = None,
) -> Response:
    """The file; archives (cameras.zip, renders.zip) are built on first download and cached.

    The ETag is the quoted SHA-256 of the content; single and multiple byte ranges are served
    (`Range: bytes=...`, with `If-Range`).
    """
    if name not in ARTIFACT_NAMES:
        raise ApiError(404, "artifact_not_found", f"unknown artifact {name!r}; one of {', '.join(ARTIFACT_NAMES)}")
    artifact = store.artifact(job, name)
    if artifact is None:
        raise ApiError(404, "artifact_not_found", f"job {job.id} has no {name} (yet)")
    etag = f'"{artifact.sha256}"'
    headers = {"ETag": etag, "Cache-Control": "private, no-cache"}
    if if_none_match is not None and _etag_matches(if_none_match, etag):
        return Response(status_code=304, headers=headers)
    media_type = _MEDIA_TYPES.get(artifact.path.suffix, "application/octet-stream")
    return FileResponse(artifact.path, media_type=media_type, filename=name, headers=headers)
