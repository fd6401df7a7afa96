"""`/v1/options`: what a new job may choose and what the server picks when it does not."""

from __future__ import annotations

from fastapi import APIRouter
from g4splat_shared.enums import InpainterBackend, Method, Preset

from g4splat.api.deps import SettingsDep
from g4splat.api.schemas import MAX_SEED, MAX_VIEWS, JobCreate, OptionsPublic, UploadLimitsPublic
from g4splat.job.context import DEFAULT_INPAINTER

router = APIRouter(prefix="/v1", tags=["jobs"])


@router.get("/options", response_model=OptionsPublic, operation_id="get_options", summary="Job options and defaults")
def get_options(settings: SettingsDep) -> OptionsPublic:
    """Needs no key: the choices and defaults are the same for every caller (the web app's form)."""
    return OptionsPublic(
        methods=list(Method),
        presets=list(Preset),
        inpainters=list(InpainterBackend),
        default_method=settings.default_method,
        default_preset=settings.default_preset,
        default_inpainter=DEFAULT_INPAINTER,
        default_seed=JobCreate.model_fields["seed"].default,
        max_views=MAX_VIEWS,
        max_seed=MAX_SEED,
        limits=UploadLimitsPublic(
            max_files=settings.max_files,
            max_file_bytes=settings.max_file_bytes,
            max_total_bytes=settings.max_total_bytes,
            max_image_pixels=settings.max_image_pixels,
        ),
        api_keys_required=bool(settings.api_keys),
    )
