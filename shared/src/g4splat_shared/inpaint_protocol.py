"""The inpaint protocol between the reconstruct worker and the inpaint workers.

A request names reference views (real photos with their cameras) and target views (renders of
novel cameras with a visibility mask each); the inpainter completes the unseen pixels of every
target. Messages carry only references: every image is a PNG in the artifact store under
``ROOT/jobs/<job_id>/inpaint/<request_id>/``, and every path in a message is relative to
``ROOT``. The request and the result are JSON files beside the images; a request whose result
file records success is done, whoever asks again.

Mask convention: a visibility mask is white (255) where the render is trustworthy (the scene
was seen there) and black (0) where the inpainter must invent content.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import numpy as np
from g4splat_shared.atomic import atomic_write_text, atomic_write_with
from g4splat_shared.camera import Camera
from g4splat_shared.enums import InpainterBackend
from PIL import Image
from pydantic import BaseModel, ConfigDict, Field, field_validator

INPAINT_TASK = "g4splat.inpaint"
REQUEST_FILE = "request.json"
RESULT_FILE = "result.json"


def inpaint_queue(backend: InpainterBackend | str) -> str:
    """The Celery queue a backend's workers serve: ``inpaint.<backend>``."""
    return f"inpaint.{InpainterBackend(backend).value}"


def request_dir(job_id: str, request_id: str) -> PurePosixPath:
    """Folder of one request, relative to the artifact root."""
    return PurePosixPath("jobs", _safe_component(job_id), "inpaint", _safe_component(request_id))


def resolve_ref(root: Path, relative: str | PurePosixPath) -> Path:
    """The absolute path of a message's relative path, refusing anything that leaves `root`."""
    rel = PurePosixPath(relative)
    if rel.is_absolute() or ".." in rel.parts or not rel.parts:
        raise ValueError(f"not a path inside the artifact store: {str(relative)!r}")
    return Path(root) / Path(*rel.parts)


def _safe_component(name: str) -> str:
    if not name or "/" in name or "\\" in name or name in (".", "..") or name.startswith("."):
        raise ValueError(f"not a safe path component: {name!r}")
    return name


class CameraSpec(BaseModel):
    """A pinhole camera as JSON (the fields of `g4splat_shared.camera.Camera`, OpenCV axes)."""

    model_config = ConfigDict(frozen=True)

    K: list[list[float]] = Field(description="[3, 3] intrinsics in pixels.")
    width: int = Field(gt=0)
    height: int = Field(gt=0)
    world_to_camera: list[list[float]] = Field(description="[4, 4] rigid transform, OpenCV axes.")
    name: str = ""

    @classmethod
    def from_camera(cls, camera: Camera) -> CameraSpec:
        return cls(
            K=np.asarray(camera.K).tolist(),
            width=camera.width,
            height=camera.height,
            world_to_camera=np.asarray(camera.world_to_camera).tolist(),
            name=camera.name,
        )

    def to_camera(self) -> Camera:
        return Camera(
            K=np.array(self.K),
            width=self.width,
            height=self.height,
            world_to_camera=np.array(self.world_to_camera),
            name=self.name,
        )


class ReferenceView(BaseModel):
    """A real photo the completion should agree with."""

    model_config = ConfigDict(frozen=True)

    image: str = Field(description="RGB PNG, relative to the artifact root.")
    camera: CameraSpec


class TargetView(BaseModel):
    """A render of a novel camera whose unseen pixels are to be completed."""

    model_config = ConfigDict(frozen=True)

    image: str = Field(description="RGB PNG of the render, relative to the artifact root.")
    mask: str = Field(description="Grey PNG, 255 = seen (keep), 0 = unseen (complete).")
    camera: CameraSpec


class InpaintParameters(BaseModel):
    """Knobs of the backends; each backend reads the ones it understands."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    opencv_radius_px: float = Field(
        3.0, gt=0, description="Neighbourhood radius of OpenCV's Telea inpainting, in pixels."
    )
    num_inference_steps: int | None = Field(
        None, ge=1, description="Denoising steps of the diffusion backends; None: the backend's own (See3D: 50)."
    )
    guidance_scale: float | None = Field(
        None,
        ge=0,
        description="Classifier-free guidance of the diffusion backends; None: the backend's own (See3D: 2.0, "
        "SD inpainting: 7.5).",
    )
    prompt: str = Field("", max_length=500, description="Text prompt for backends that take one.")


class InpaintRequest(BaseModel):
    """One batch of targets to complete for one job."""

    model_config = ConfigDict(frozen=True)

    request_id: str = Field(min_length=1, max_length=128, pattern=r"^[A-Za-z0-9][A-Za-z0-9_-]*$")
    job_id: str = Field(min_length=1, max_length=128, pattern=r"^[A-Za-z0-9][A-Za-z0-9_-]*$")
    backend: InpainterBackend
    seed: int = Field(ge=0)
    references: list[ReferenceView] = Field(default_factory=list)
    targets: list[TargetView] = Field(min_length=1)
    parameters: InpaintParameters = Field(default_factory=InpaintParameters)

    @field_validator("references", "targets")
    @classmethod
    def _paths_inside_store(cls, views: list[ReferenceView | TargetView]) -> list[ReferenceView | TargetView]:
        for view in views:
            for rel in (view.image, getattr(view, "mask", None)):
                if rel is not None:
                    resolve_ref(Path("/"), rel)
        return views

    def folder(self) -> PurePosixPath:
        return request_dir(self.job_id, self.request_id)

    def result_ref(self) -> PurePosixPath:
        return self.folder() / RESULT_FILE

    def request_ref(self) -> PurePosixPath:
        return self.folder() / REQUEST_FILE

    def completed_ref(self, index: int) -> PurePosixPath:
        """Where the completed image of target `index` goes."""
        return self.folder() / "completed" / f"{index:03d}.png"


class InpaintTimings(BaseModel):
    model_config = ConfigDict(frozen=True)

    load_s: float = Field(0.0, ge=0, description="Model loading charged to this request (0 when warm).")
    inpaint_s: float = Field(ge=0, description="Time inside the backend.")
    total_s: float = Field(ge=0, description="Reading inputs, inpainting and writing outputs.")


class InpaintError(BaseModel):
    model_config = ConfigDict(frozen=True)

    code: str
    message: str


class InpaintResult(BaseModel):
    """The answer to a request: one completed image per target, in the targets' order."""

    model_config = ConfigDict(frozen=True)

    request_id: str
    job_id: str
    backend: InpainterBackend
    completed: list[str] = Field(default_factory=list, description="RGB PNGs, relative to the root.")
    timings: InpaintTimings | None = None
    error: InpaintError | None = None

    @property
    def succeeded(self) -> bool:
        return self.error is None


@dataclass(frozen=True)
class InpaintImages:
    """The pixels of a request, in the order of its views.

    Attributes:
        references: [H_r, W_r, 3] uint8 photos, one per reference view.
        targets: [H, W, 3] uint8 renders, one per target view.
        seen: [H, W] bool visibility masks matching `targets` (True = keep the render).
    """

    references: tuple[np.ndarray, ...]
    targets: tuple[np.ndarray, ...]
    seen: tuple[np.ndarray, ...]

    def __post_init__(self) -> None:
        if len(self.targets) != len(self.seen):
            raise ValueError(f"{len(self.targets)} targets but {len(self.seen)} masks")
        for index, (image, mask) in enumerate(zip(self.targets, self.seen)):
            if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
                raise ValueError(f"target {index}: expected [H, W, 3] uint8, got {image.shape} {image.dtype}")
            if mask.shape != image.shape[:2] or mask.dtype != np.bool_:
                raise ValueError(f"target {index}: mask {mask.shape} {mask.dtype} does not match {image.shape[:2]}")


def content_request_id(
    backend: InpainterBackend,
    seed: int,
    arrays: list[np.ndarray],
    cameras: list[Camera],
    parameters: InpaintParameters,
) -> str:
    """A request id derived from everything that determines the answer.

    A job that resumes and asks the same question again gets the same id, so the stored
    answer is reused instead of being computed (and written) a second time.
    """
    digest = hashlib.sha256()
    digest.update(f"{InpainterBackend(backend).value}:{seed}:".encode())
    digest.update(parameters.model_dump_json().encode())
    for array in arrays:
        contiguous = np.ascontiguousarray(array)
        digest.update(f"{contiguous.dtype}{contiguous.shape}".encode())
        digest.update(contiguous.tobytes())
    for camera in cameras:
        digest.update(CameraSpec.from_camera(camera).model_dump_json().encode())
    return f"rq-{digest.hexdigest()[:32]}"


def write_rgb_png(root: Path, relative: str | PurePosixPath, image: np.ndarray) -> None:
    """Store an [H, W, 3] uint8 image at `relative` (atomically)."""
    array = np.asarray(image)
    if array.ndim != 3 or array.shape[2] != 3 or array.dtype != np.uint8:
        raise ValueError(f"expected an [H, W, 3] uint8 image, got {array.shape} {array.dtype}")
    _write_png(resolve_ref(root, relative), Image.fromarray(array, mode="RGB"))


def write_mask_png(root: Path, relative: str | PurePosixPath, seen: np.ndarray) -> None:
    """Store an [H, W] bool visibility mask (True = seen) as a 0/255 grey PNG."""
    mask = np.asarray(seen)
    if mask.ndim != 2:
        raise ValueError(f"expected an [H, W] mask, got {mask.shape}")
    _write_png(resolve_ref(root, relative), Image.fromarray(np.where(mask, 255, 0).astype(np.uint8)))


def read_rgb_png(root: Path, relative: str | PurePosixPath) -> np.ndarray:
    """[H, W, 3] uint8."""
    with Image.open(resolve_ref(root, relative)) as img:
        return np.asarray(img.convert("RGB"), dtype=np.uint8).copy()


def read_mask_png(root: Path, relative: str | PurePosixPath) -> np.ndarray:
    """[H, W] bool, True where the grey value is at least 128 (seen)."""
    with Image.open(resolve_ref(root, relative)) as img:
        return np.asarray(img.convert("L")) >= 128


def _write_png(path: Path, image: Image.Image) -> None:
    atomic_write_with(path, lambda tmp: image.save(tmp, format="PNG"))


def write_request_images(root: Path, request: InpaintRequest, images: InpaintImages) -> None:
    """Store the pixels of `images` at the paths `request` names."""
    if len(images.references) != len(request.references) or len(images.targets) != len(request.targets):
        raise ValueError("the images do not match the request's views")
    for reference, image in zip(request.references, images.references, strict=True):
        write_rgb_png(root, reference.image, image)
    for target, image, seen in zip(request.targets, images.targets, images.seen, strict=True):
        write_rgb_png(root, target.image, image)
        write_mask_png(root, target.mask, seen)


def read_request_images(root: Path, request: InpaintRequest) -> InpaintImages:
    """The pixels a stored request names."""
    return InpaintImages(
        references=tuple(read_rgb_png(root, view.image) for view in request.references),
        targets=tuple(read_rgb_png(root, view.image) for view in request.targets),
        seen=tuple(read_mask_png(root, view.mask) for view in request.targets),
    )


def load_result(root: Path, request: InpaintRequest) -> InpaintResult | None:
    """The stored result of `request`, or None when there is none yet."""
    path = resolve_ref(root, request.result_ref())
    if not path.exists():
        return None
    return InpaintResult.model_validate_json(path.read_text())


def save_result(root: Path, result: InpaintResult, request: InpaintRequest) -> None:
    atomic_write_text(resolve_ref(root, request.result_ref()), result.model_dump_json(indent=2) + "\n")
