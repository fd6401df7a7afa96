"""Answer one stored inpaint request: idempotent by request id, result file written last."""

from __future__ import annotations

import logging
import time
from pathlib import Path

from g4splat_shared.enums import InpainterBackend
from g4splat_shared.inpaint_protocol import (
    InpaintError,
    InpaintRequest,
    InpaintResult,
    InpaintTimings,
    load_result,
    read_request_images,
    resolve_ref,
    save_result,
    write_rgb_png,
)

from g4splat_inpainter.backends import BackendUnavailable, InpaintBackend, load_backend
from g4splat_inpainter.runtime import RuntimeOptions

log = logging.getLogger(__name__)


class BackendPool:
    """The backends a process has loaded, each loaded once and kept."""

    def __init__(self, weights_dir: Path | None, runtime: RuntimeOptions | None = None) -> None:
        self.weights_dir = weights_dir
        self.runtime = runtime or RuntimeOptions()
        self._loaded: dict[InpainterBackend, InpaintBackend] = {}

    def get(self, backend: InpainterBackend) -> tuple[InpaintBackend, float]:
        """The loaded backend and the seconds this call spent loading it (0 when warm)."""
        if backend in self._loaded:
            return self._loaded[backend], 0.0
        start = time.perf_counter()
        instance = load_backend(backend, self.weights_dir, self.runtime)
        self._loaded[backend] = instance
        return instance, time.perf_counter() - start


def handle_request(root: Path, request_ref: str, pool: BackendPool) -> InpaintResult:
    """Complete the targets of the request stored at `request_ref` (relative to `root`).

    A request whose stored result succeeded is answered from the store without running the
    backend again. Failures are stored as a result with an error, so the client stops waiting
    at once; a later ask retries them.
    """
    request = InpaintRequest.model_validate_json(resolve_ref(root, request_ref).read_text())
    stored = load_result(root, request)
    if stored is not None and stored.succeeded:
        return stored
    start = time.perf_counter()
    try:
        result = _complete(root, request, pool, start)
    except BackendUnavailable as exc:
        result = _failure(request, exc.code, str(exc))
    except Exception as exc:
        log.exception("inpaint request %s failed", request.request_id)
        result = _failure(request, "inpaint_failed", f"{type(exc).__name__}: {exc}")
    save_result(root, result, request)
    return result


def _complete(root: Path, request: InpaintRequest, pool: BackendPool, start: float) -> InpaintResult:
    backend, load_s = pool.get(request.backend)
    images = read_request_images(root, request)
    begin = time.perf_counter()
    completed = backend.inpaint(request, images)
    inpaint_s = time.perf_counter() - begin
    if len(completed) != len(request.targets):
        raise RuntimeError(f"backend returned {len(completed)} images for {len(request.targets)} targets")
    refs = []
    for index, (image, target) in enumerate(zip(completed, images.targets)):
        if image.shape != target.shape:
            raise RuntimeError(f"backend returned {image.shape} for a {target.shape} target")
        ref = request.completed_ref(index)
        write_rgb_png(root, ref, image)
        refs.append(str(ref))
    return InpaintResult(
        request_id=request.request_id,
        job_id=request.job_id,
        backend=request.backend,
        completed=refs,
        timings=InpaintTimings(load_s=load_s, inpaint_s=inpaint_s, total_s=time.perf_counter() - start),
    )


def _failure(request: InpaintRequest, code: str, message: str) -> InpaintResult:
    return InpaintResult(
        request_id=request.request_id,
        job_id=request.job_id,
        backend=request.backend,
        error=InpaintError(code=code, message=message),
    )
