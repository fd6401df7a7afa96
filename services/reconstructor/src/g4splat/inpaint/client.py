"""The one inpaint client of the reconstructor, with two transports.

- `InProcessTransport` calls a backend in this process (what `g4splat run` uses).
- `QueueTransport` stores the request in the artifact store, sends its path to the queue
  ``inpaint.<backend>`` and waits for the result file an inpaint worker writes beside it.

Stages ask `current_inpaint_client()`; the reconstruct worker installs a queue client for the
job it runs with `using_inpaint_client`.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Iterator, Sequence
from contextvars import ContextVar
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np
from g4splat_shared.atomic import atomic_write_text
from g4splat_shared.camera import Camera
from g4splat_shared.enums import InpainterBackend
from g4splat_shared.inpaint_protocol import (
    INPAINT_TASK,
    CameraSpec,
    InpaintImages,
    InpaintParameters,
    InpaintRequest,
    InpaintResult,
    InpaintTimings,
    ReferenceView,
    TargetView,
    content_request_id,
    inpaint_queue,
    load_result,
    read_rgb_png,
    request_dir,
    resolve_ref,
    write_request_images,
)

if TYPE_CHECKING:
    from g4splat_inpainter.handler import BackendPool
    from g4splat_inpainter.runtime import RuntimeOptions


class InpaintTimeout(Exception):
    """No inpaint worker answered in time (none running for the backend, or all busy)."""

    code = "inpaint_timeout"


class InpaintFailed(Exception):
    """The inpainter answered with an error (e.g. a backend without its weights)."""

    def __init__(self, message: str, code: str = "inpaint_failed") -> None:
        super().__init__(message)
        self.code = code


@dataclass(frozen=True)
class InpaintView:
    """A reference photo: image [H, W, 3] uint8 and its camera."""

    image: np.ndarray
    camera: Camera


@dataclass(frozen=True)
class InpaintTarget:
    """A render to complete: image [H, W, 3] uint8, seen [H, W] bool (True = keep), camera."""

    image: np.ndarray
    seen: np.ndarray
    camera: Camera


@dataclass(frozen=True)
class InpaintOutput:
    """The completed targets, [H, W, 3] uint8 each, in the order they were given."""

    request_id: str
    images: tuple[np.ndarray, ...]
    timings: InpaintTimings


class InpaintTransport(Protocol):
    def run(self, request: InpaintRequest, images: InpaintImages) -> tuple[list[np.ndarray], InpaintTimings]: ...


class InProcessTransport:
    """Runs the backend here, loading each backend once per transport (on its first request).

    Args:
        weights_dir: the folder holding one ``<backend>/`` folder per diffusion backend.
        runtime: device, precision and memory options of the models
            (`g4splat_inpainter.runtime.RuntimeOptions`); None: the inpainter's settings from
            the ``G4SPLAT_INPAINT_*`` environment, on `device` unless they name one.
        device: the torch device when `runtime` is None.
    """

    def __init__(
        self, weights_dir: Path | None = None, runtime: RuntimeOptions | None = None, device: str | None = None
    ) -> None:
        self.weights_dir = weights_dir
        self.runtime = runtime
        self.device = device
        self._pool: BackendPool | None = None

    def _backend_pool(self) -> BackendPool:
        if self._pool is None:
            try:
                from g4splat_inpainter.handler import BackendPool
                from g4splat_inpainter.settings import InpainterSettings
            except ImportError as exc:
                raise ImportError(
                    "in-process inpainting needs the inpainter package: pip install -e services/inpainter"
                ) from exc
            runtime = self.runtime if self.runtime is not None else InpainterSettings().runtime(self.device)
            self._pool = BackendPool(self.weights_dir, runtime)
        return self._pool

    def run(self, request: InpaintRequest, images: InpaintImages) -> tuple[list[np.ndarray], InpaintTimings]:
        from g4splat_inpainter.backends import BackendUnavailable

        start = time.perf_counter()
        try:
            backend, load_s = self._backend_pool().get(request.backend)
        except BackendUnavailable as exc:
            raise InpaintFailed(str(exc), code=exc.code) from exc
        begin = time.perf_counter()
        completed = backend.inpaint(request, images)
        end = time.perf_counter()
        return list(completed), InpaintTimings(load_s=load_s, inpaint_s=end - begin, total_s=end - start)


class QueueTransport:
    """Sends requests to the inpaint workers through the broker; images travel by the store.

    Args:
        artifact_root: the store root shared with the inpaint workers.
        broker_url: the Celery broker (Redis) URL.
        timeout_s: how long to wait for a result before raising `InpaintTimeout`.
        poll_s: how often the result file is looked for.
        visibility_timeout_s: the broker's re-delivery timeout (as the workers have it).
    """

    def __init__(
        self,
        artifact_root: Path,
        broker_url: str,
        *,
        timeout_s: float = 600.0,
        poll_s: float = 0.1,
        visibility_timeout_s: int = 3600,
    ) -> None:
        self.root = Path(artifact_root)
        self.broker_url = broker_url
        self.timeout_s = timeout_s
        self.poll_s = poll_s
        self.visibility_timeout_s = visibility_timeout_s

    def run(self, request: InpaintRequest, images: InpaintImages) -> tuple[list[np.ndarray], InpaintTimings]:
        stored = load_result(self.root, request)
        if stored is None or not stored.succeeded:
            self._submit(request, images)
            stored = self._wait(request)
        if stored.error is not None:
            raise InpaintFailed(stored.error.message, code=stored.error.code)
        completed = [read_rgb_png(self.root, ref) for ref in stored.completed]
        return completed, stored.timings or InpaintTimings(inpaint_s=0.0, total_s=0.0)

    def _submit(self, request: InpaintRequest, images: InpaintImages) -> None:
        from g4splat.worker.celery_app import celery_for

        result_path = resolve_ref(self.root, request.result_ref())
        # A stored failure would end the wait at once; the new ask must see a fresh answer.
        result_path.unlink(missing_ok=True)
        write_request_images(self.root, request, images)
        atomic_write_text(resolve_ref(self.root, request.request_ref()), request.model_dump_json(indent=2) + "\n")
        celery_for(self.broker_url, self.visibility_timeout_s).send_task(
            INPAINT_TASK, args=[str(request.request_ref())], queue=inpaint_queue(request.backend)
        )

    def _wait(self, request: InpaintRequest) -> InpaintResult:
        deadline = time.monotonic() + self.timeout_s
        while True:
            stored = load_result(self.root, request)
            if stored is not None:
                return stored
            if time.monotonic() >= deadline:
                queue = inpaint_queue(request.backend)
                raise InpaintTimeout(
                    f"no inpaint worker answered request {request.request_id} on queue {queue} within "
                    f"{self.timeout_s:g} s; start one with `g4splat worker inpaint --backend "
                    f"{request.backend.value}`"
                )
            time.sleep(self.poll_s)


class InpaintClient:
    """Builds requests for one job and sends them through a transport."""

    def __init__(self, transport: InpaintTransport, job_id: str = "local") -> None:
        self.transport = transport
        self.job_id = job_id

    def inpaint(
        self,
        backend: InpainterBackend,
        seed: int,
        targets: Sequence[InpaintTarget],
        references: Sequence[InpaintView] = (),
        parameters: InpaintParameters | None = None,
        request_id: str | None = None,
    ) -> InpaintOutput:
        """Complete the unseen pixels of `targets`.

        Args:
            backend: the inpainter.
            seed: seeds the backend (diffusion noise; the mock's pattern).
            targets: renders with visibility masks and cameras.
            references: real photos with cameras, for backends that condition on them.
            parameters: backend knobs (defaults when None).
            request_id: defaults to a digest of everything above, so asking again after a
                resume reuses the stored answer.
        Returns:
            One completed [H, W, 3] uint8 image per target.
        Raises:
            InpaintFailed: the backend refused or failed. InpaintTimeout: no worker answered.
        """
        backend = InpainterBackend(backend)
        parameters = parameters or InpaintParameters()
        images = InpaintImages(
            references=tuple(np.asarray(v.image) for v in references),
            targets=tuple(np.asarray(t.image) for t in targets),
            seen=tuple(np.asarray(t.seen, dtype=bool) for t in targets),
        )
        if request_id is None:
            request_id = content_request_id(
                backend,
                seed,
                [*images.references, *images.targets, *images.seen],
                [v.camera for v in references] + [t.camera for t in targets],
                parameters,
            )
        folder = request_dir(self.job_id, request_id)
        request = InpaintRequest(
            request_id=request_id,
            job_id=self.job_id,
            backend=backend,
            seed=seed,
            references=[
                ReferenceView(
                    image=str(folder / "references" / f"{i:03d}.png"), camera=CameraSpec.from_camera(v.camera)
                )
                for i, v in enumerate(references)
            ],
            targets=[
                TargetView(
                    image=str(folder / "targets" / f"{i:03d}.png"),
                    mask=str(folder / "masks" / f"{i:03d}.png"),
                    camera=CameraSpec.from_camera(t.camera),
                )
                for i, t in enumerate(targets)
            ],
            parameters=parameters,
        )
        completed, timings = self.transport.run(request, images)
        return InpaintOutput(request_id=request_id, images=tuple(completed), timings=timings)


_current: ContextVar[InpaintClient | None] = ContextVar("g4splat_inpaint_client", default=None)
# The client `current_inpaint_client` made when none was installed; kept apart from `_current`
# so that installing one (`local_inpaint_client`, a worker's) always wins over it.
_fallback: ContextVar[InpaintClient | None] = ContextVar("g4splat_inpaint_fallback", default=None)


def current_inpaint_client() -> InpaintClient:
    """The client installed for the running job, else an in-process one (job id 'local').

    The in-process fallback finds diffusion weights under ``$G4SPLAT_WEIGHTS_DIR``.
    """
    client = _current.get()
    if client is None:
        client = _fallback.get()
        if client is None:
            weights = os.environ.get("G4SPLAT_WEIGHTS_DIR")
            client = InpaintClient(InProcessTransport(Path(weights) if weights else None))
            _fallback.set(client)
    return client


@contextlib.contextmanager
def local_inpaint_client(weights_dir: Path | None, device: str | None = None) -> Iterator[InpaintClient]:
    """An in-process client with the weights in `weights_dir` for the block, unless a client is
    installed already (the worker's, a test's): then that one."""
    installed = _current.get()
    if installed is not None:
        yield installed
        return
    with using_inpaint_client(InpaintClient(InProcessTransport(weights_dir, device=device))) as client:
        yield client


@contextlib.contextmanager
def using_inpaint_client(client: InpaintClient) -> Iterator[InpaintClient]:
    """Make `client` the one `current_inpaint_client` returns inside the block."""
    token = _current.set(client)
    try:
        yield client
    finally:
        _current.reset(token)
