"""The one inpaint client of the reconstructor, with two transports.

- `InProcessTransport` calls a backend in this process (what `g4splat run` uses).
- `QueueTransport` stores the request in the artifact store, sends its path to the queue
  ``inpaint.<backend>`` and waits for the result file an inpaint worker writes beside it.

Stages receive the client through the job context (`JobContext.inpaint_client`): `g4splat run`
passes an in-process one (`in_process_client`), the reconstruct worker a queue client filed
under the job's id.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from g4splat_shared.atomic import atomic_write_text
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
from g4splat_shared.queues import celery_delivery_settings

from g4splat.job.inpaint import InpaintFailed, InpaintOutput, InpaintTarget, InpaintTimeout, InpaintView

if TYPE_CHECKING:
    from g4splat_inpainter.handler import BackendPool
    from g4splat_inpainter.runtime import RuntimeOptions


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
        result_path = resolve_ref(self.root, request.result_ref())
        # A stored failure would end the wait at once; the new ask must see a fresh answer.
        result_path.unlink(missing_ok=True)
        write_request_images(self.root, request, images)
        atomic_write_text(resolve_ref(self.root, request.request_ref()), request.model_dump_json(indent=2) + "\n")
        _producer(self.broker_url, self.visibility_timeout_s).send_task(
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


def in_process_client(weights_dir: Path | None = None, device: str | None = None) -> InpaintClient:
    """A client whose backends run in this process (job id 'local'), as `g4splat run` uses;
    `device` as `InProcessTransport`'s."""
    return InpaintClient(InProcessTransport(weights_dir, device=device))


@functools.lru_cache(maxsize=8)
def _producer(broker_url: str, visibility_timeout_s: int) -> Any:
    """A Celery app that only sends inpaint requests (one per broker, cached per process)."""
    from celery import Celery

    app = Celery("g4splat-inpaint-client", broker=broker_url, set_as_current=False)
    app.conf.update(celery_delivery_settings(visibility_timeout_s))
    return app
