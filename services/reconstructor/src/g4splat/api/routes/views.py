"""`/v1/jobs/{id}/views`, `/loops` and `/images/...`: what the web app shows of a finished job.

Read-only: the cameras and photos of a job, its test renders and the generative loops' report,
from the job folder as the stages leave it (see `g4splat.api.job_views`).
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse
from g4splat_shared.jobs import JobRecord

from g4splat.api import job_views
from g4splat.api.deps import OwnedJobDep, StoreDep
from g4splat.api.errors import ApiError
from g4splat.api.schemas import (
    CameraViewPublic,
    HeldOutViewPublic,
    ImagePublic,
    JobLoopsPublic,
    JobViewsPublic,
    LoopReportPublic,
    LoopViewPublic,
    error_responses,
)

router = APIRouter(prefix="/v1/jobs", tags=["views"])

_MEDIA_TYPES = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg"}
_COLLECTIONS = ", ".join([*(c.value for c in job_views.ImageCollection), "loop<N>"])


def _image_url(job: JobRecord, collection: str, name: str | None) -> str | None:
    return f"/v1/jobs/{job.id}/images/{collection}/{name}" if name else None


def _camera_public(job: JobRecord, view: job_views.CameraView) -> CameraViewPublic:
    collection = job_views.ImageCollection.GENERATED if view.kind == "generated" else job_views.ImageCollection.PHOTOS
    cam = view.camera
    return CameraViewPublic(
        kind=view.kind,
        name=cam.name,
        width=cam.width,
        height=cam.height,
        K=cam.K.tolist(),
        world_to_camera=cam.world_to_camera.tolist(),
        image_url=_image_url(job, collection.value, view.image),
    )


def _views_public(store_dir, job: JobRecord) -> JobViewsPublic:
    try:
        cameras = job_views.camera_views(store_dir)
    except ValueError as exc:
        raise ApiError(500, "invalid_cameras", f"job {job.id} has unreadable cameras: {exc}") from None
    test = [
        HeldOutViewPublic(
            name=v.name,
            render_url=_image_url(job, job_views.ImageCollection.TEST_RENDERS.value, v.render),
            photo_url=_image_url(job, job_views.ImageCollection.PHOTOS.value, v.photo),
        )
        for v in job_views.held_out_views(store_dir)
    ]
    renders = [
        ImagePublic(name=name, url=_image_url(job, job_views.ImageCollection.RENDERS.value, name))
        for name in job_views.renders(store_dir)
    ]
    return JobViewsPublic(cameras=[_camera_public(job, v) for v in cameras], test=test, renders=renders)


@router.get(
    "/{job_id}/views",
    response_model=JobViewsPublic,
    operation_id="get_job_views",
    summary="Cameras, photos and renders of a job",
    responses=error_responses(401, 404),
)
async def get_job_views(job: OwnedJobDep, store: StoreDep) -> JobViewsPublic:
    """The training and generated cameras (with their images), and the test views' renders beside
    their photos. Lists are empty until the stages that write them have run."""
    return await run_in_threadpool(_views_public, store.job_dir(job.id), job)


@router.get(
    "/{job_id}/loops",
    response_model=JobLoopsPublic,
    operation_id="get_job_loops",
    summary="The generative loops' report of a job",
    responses=error_responses(401, 404),
)
def get_job_loops(job: OwnedJobDep, store: StoreDep) -> JobLoopsPublic:
    """Per loop: its stage's figures (candidates, views made, training) and, per generated view,
    the render, the unseen mask, the inpainter's completion and the image trained on."""
    loops = [
        LoopReportPublic(
            loop=r.loop,
            status=r.status,
            seconds=r.seconds,
            summary=r.summary,
            views=[
                LoopViewPublic(
                    name=v.name, pictures={kind: _image_url(job, f"loop{r.loop}", f) for kind, f in v.pictures.items()}
                )
                for v in r.views
            ],
        )
        for r in job_views.loop_reports(store.job_dir(job.id))
    ]
    report = store.artifact(job, "report.html")
    return JobLoopsPublic(data=loops, report_url=f"/v1/jobs/{job.id}/artifacts/report.html" if report else None)


@router.get(
    "/{job_id}/images/{collection}/{name}",
    response_class=FileResponse,
    response_model=None,
    operation_id="get_job_image",
    summary="An image of a job",
    responses={
        200: {"description": "The image.", "content": {"image/png": {}, "image/jpeg": {}}},
        **error_responses(401, 404),
    },
)
def get_job_image(
    job: OwnedJobDep,
    store: StoreDep,
    collection: Annotated[str, Path(description=f"One of: {_COLLECTIONS}.")],
    name: Annotated[str, Path(description="The image's file name, as the views and loops list it.")],
) -> FileResponse:
    """A photo, a generated view, a render or a loop picture, by the URL `views` or `loops` gave."""
    path = job_views.image_path(store.job_dir(job.id), collection, name)
    if path is None:
        raise ApiError(404, "image_not_found", f"job {job.id} has no image {collection}/{name}")
    return FileResponse(
        path, media_type=_MEDIA_TYPES.get(path.suffix.lower(), "application/octet-stream"),
        headers={"Cache-Control": "private, no-cache"},
    )
