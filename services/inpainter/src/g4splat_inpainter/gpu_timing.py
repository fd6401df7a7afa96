"""Time each diffusion backend on one request at the paper's sizes, with random weights.

Used by `scripts/gpu_check.py` on a GPU machine (full-size models) and by the tests on the CPU
(`size="tiny"`, a small request): the same code builds the models (`Backend.from_random`),
makes a seeded request of random renders with half-seen masks on a circle of cameras, and
reports the load and request seconds and, on CUDA, the peak GPU memory.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at
from g4splat_shared.enums import InpainterBackend
from g4splat_shared.inpaint_protocol import (
    CameraSpec,
    InpaintImages,
    InpaintParameters,
    InpaintRequest,
    ReferenceView,
    TargetView,
)

from g4splat_inpainter.backends import DIFFUSION_PACKAGES, BackendUnavailable, diffusion_module
from g4splat_inpainter.runtime import RuntimeOptions


@dataclass(frozen=True)
class RequestShape:
    """References and targets of one timed request, their size in pixels."""

    references: int
    targets: int
    width: int
    height: int


# The paper's settings per backend (issue 13): See3D 5 references + 10 targets at 512x512;
# SEVA T = 21 frames at 576x576 (here 1 reference + 20 targets); ViewCrafter 25 frames at
# 320x512 (1 + 24); generic SD-2 inpainting 10 views at 512x512.
PAPER_REQUESTS: dict[InpainterBackend, RequestShape] = {
    InpainterBackend.SEE3D: RequestShape(5, 10, 512, 512),
    InpainterBackend.SEVA: RequestShape(1, 20, 576, 576),
    InpainterBackend.VIEWCRAFTER: RequestShape(1, 24, 512, 320),
    InpainterBackend.DIFFUSERS: RequestShape(0, 10, 512, 512),
}
TINY_REQUEST = RequestShape(1, 2, 64, 48)
# The model each backend is timed with at size "full", where it is not the backend's default:
# ViewCrafter's paper-size request (25 frames of 320x512) is its 320x512 release.
FULL_MODELS: dict[InpainterBackend, str] = {InpainterBackend.VIEWCRAFTER: "viewcrafter_25_512"}


def timing_request(backend: InpainterBackend, shape: RequestShape, steps: int | None, seed: int = 0):
    """A request and its pixels: random renders, the right half of each target unseen."""
    rng = np.random.default_rng(seed)
    cameras = []
    for index in range(shape.references + shape.targets):
        angle = 2 * np.pi * index / (shape.references + shape.targets)
        eye = np.array([2.0 * np.cos(angle), 0.0, 2.0 * np.sin(angle)])
        w2c = look_at(eye, np.zeros(3), np.array([0.0, -1.0, 0.0]))
        K = intrinsics_from_fov(shape.width, shape.height, 60.0)
        cameras.append(CameraSpec.from_camera(Camera(K=K, width=shape.width, height=shape.height, world_to_camera=w2c)))
    request = InpaintRequest(
        request_id="gpu-check", job_id="gpu-check", backend=backend, seed=seed,
        references=[ReferenceView(image=f"r/{i}.png", camera=cameras[i]) for i in range(shape.references)],
        targets=[
            TargetView(image=f"t/{i}.png", mask=f"m/{i}.png", camera=cameras[shape.references + i])
            for i in range(shape.targets)
        ],
        parameters=InpaintParameters(num_inference_steps=steps),
    )  # fmt: skip
    seen = np.ones((shape.height, shape.width), dtype=bool)
    seen[:, shape.width // 2 :] = False
    pixels = (shape.height, shape.width, 3)
    images = InpaintImages(
        references=tuple(rng.integers(0, 256, pixels, dtype=np.uint8) for _ in range(shape.references)),
        targets=tuple(rng.integers(0, 256, pixels, dtype=np.uint8) for _ in range(shape.targets)),
        seen=(seen,) * shape.targets,
    )
    return request, images


def time_backend(
    backend: InpainterBackend,
    size: str,
    runtime: RuntimeOptions,
    shape: RequestShape | None = None,
    steps: int | None = None,
) -> dict[str, Any]:
    """Build `backend` at `size` with random weights and time one request.

    Returns:
        {"backend", "size", "request", "steps", "load_s", "seconds_per_request",
        "peak_gpu_memory_gb" (CUDA only), "outputs_ok"} or {"backend", "skipped": reason}
        when the backend's package or a library is missing, or {"error": ...} on failure.
    """
    import torch

    shape = shape or (PAPER_REQUESTS[backend] if size == "full" else TINY_REQUEST)
    report: dict[str, Any] = {"backend": backend.value, "size": size, "request": asdict(shape), "steps": steps}
    try:
        module = diffusion_module(backend, "backend")
    except BackendUnavailable as exc:
        return {**report, "skipped": str(exc)}
    on_cuda = runtime.on_cuda and torch.cuda.is_available()
    try:
        if on_cuda:
            torch.cuda.empty_cache()
            torch.cuda.reset_peak_memory_stats()
        start = time.perf_counter()
        model = FULL_MODELS.get(backend, size) if size == "full" else size
        report["model"] = model
        instance = module.Backend.from_random(model, runtime, seed=runtime.seed)
        report["load_s"] = round(time.perf_counter() - start, 3)
        request, images = timing_request(backend, shape, steps, seed=runtime.seed)
        if on_cuda:
            torch.cuda.synchronize()
        start = time.perf_counter()
        out = instance.inpaint(request, images)
        if on_cuda:
            torch.cuda.synchronize()
            report["peak_gpu_memory_gb"] = round(torch.cuda.max_memory_allocated() / 2**30, 2)
        report["seconds_per_request"] = round(time.perf_counter() - start, 3)
        report["outputs_ok"] = len(out) == shape.targets and all(
            o.shape == t.shape and o.dtype == np.uint8 for o, t in zip(out, images.targets)
        )
    except Exception as exc:  # a diagnostic: one failing backend must not hide the others' numbers
        report["error"] = f"{type(exc).__name__}: {exc}"
    finally:
        if on_cuda:
            torch.cuda.empty_cache()
    return report


def time_all(size: str, runtime: RuntimeOptions, steps: int | None = None) -> list[dict[str, Any]]:
    """`time_backend` for every diffusion backend in the registry, in its order."""
    return [time_backend(backend, size, runtime, steps=steps) for backend in DIFFUSION_PACKAGES]
