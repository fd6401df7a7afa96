"""The ViewCrafter backend on tiny weights: camera-path clips, loading, a whole request."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from g4splat_shared.camera import Camera
from g4splat_shared.enums import InpainterBackend
from g4splat_shared.inpaint_protocol import (
    CameraSpec,
    InpaintImages,
    InpaintParameters,
    InpaintRequest,
    ReferenceView,
    TargetView,
)

torch = pytest.importorskip("torch")

from g4splat_inpainter.backends import load_backend  # noqa: E402
from g4splat_inpainter.backends.base import BackendUnavailable  # noqa: E402
from g4splat_inpainter.backends.viewcrafter.backend import Backend  # noqa: E402
from g4splat_inpainter.backends.viewcrafter.video import clip_frames, plan_clips, to_target  # noqa: E402
from g4splat_inpainter.backends.viewcrafter.weights import write_tiny_weights  # noqa: E402
from g4splat_inpainter.runtime import RuntimeOptions  # noqa: E402


def camera_at(x: float, yaw_deg: float = 0.0, size: tuple[int, int] = (40, 30)) -> Camera:
    """A camera at (x, 0, 0) looking along +z turned by `yaw_deg` about y."""
    yaw = np.radians(yaw_deg)
    rotation = np.array([[np.cos(yaw), 0, -np.sin(yaw)], [0, 1, 0], [np.sin(yaw), 0, np.cos(yaw)]])
    w2c = np.eye(4)
    w2c[:3, :3] = rotation
    w2c[:3, 3] = -rotation @ np.array([x, 0.0, 0.0])
    width, height = size
    return Camera(K=np.array([[30.0, 0, width / 2], [0, 30.0, height / 2], [0, 0, 1]]), width=width, height=height,
                  world_to_camera=w2c)  # fmt: skip


def test_targets_are_chained_along_the_path_from_the_nearest_photo():
    positions = [3.0, 0.5, 2.0, 1.0, 2.5, 1.5]
    targets = [camera_at(x) for x in positions]
    references = [camera_at(10.0), camera_at(0.0)]
    clips = plan_clips(references, targets, frames=4)
    ordered = [positions[i] for clip in clips for i in clip.targets]
    assert ordered == sorted(positions)
    assert [len(c.targets) for c in clips] == [3, 3]
    assert clips[0].reference == 1 and clips[1].reference == 1
    assert sorted(i for c in clips for i in c.targets) == list(range(len(targets)))


def test_a_clip_opens_with_its_photo_blackens_holes_and_repeats_its_last_render():
    from g4splat_inpainter.backends.viewcrafter.video import Clip

    photo = np.full((30, 40, 3), 200, np.uint8)
    render = np.full((30, 40, 3), 100, np.uint8)
    seen = np.zeros((30, 40), bool)
    seen[:, :20] = True
    frames = clip_frames(Clip(reference=0, targets=(0,)), [photo], [render], [seen], frames=3, size=(16, 24))
    assert frames.shape == (3, 16, 24, 3)
    assert np.allclose(frames[0], 200 / 127.5 - 1)
    assert np.allclose(frames[1][:, :8], 100 / 127.5 - 1) and np.allclose(frames[1][:, 14:], -1.0)
    assert np.array_equal(frames[2], frames[1])
    out = to_target(np.zeros((16, 24, 3), np.float32), render, seen)
    assert out.shape == (30, 40, 3) and (out[seen] == 100).all() and (out[~seen] == 128).all()


@pytest.fixture(scope="module")
def weights(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("weights")
    write_tiny_weights(root / "viewcrafter", seed=3)
    return root


def _request(targets: int, seed: int = 7, steps: int | None = 3) -> tuple[InpaintRequest, InpaintImages]:
    rng = np.random.default_rng(0)
    cams = [camera_at(0.3 * i, 5.0 * i) for i in range(targets)]
    refs = [camera_at(-0.2, size=(48, 32))]
    request = InpaintRequest(
        request_id="r1",
        job_id="j1",
        backend=InpainterBackend.VIEWCRAFTER,
        seed=seed,
        references=[ReferenceView(image="r/0.png", camera=CameraSpec.from_camera(c)) for c in refs],
        targets=[TargetView(image=f"t/{i}.png", mask=f"m/{i}.png", camera=CameraSpec.from_camera(c)) for i, c in enumerate(cams)],
        parameters=InpaintParameters(num_inference_steps=steps),
    )
    seen = [rng.random((30, 40)) > 0.4 for _ in cams]
    images = InpaintImages(
        references=(rng.integers(0, 255, (32, 48, 3), dtype=np.uint8),),
        targets=tuple(rng.integers(0, 255, (30, 40, 3), dtype=np.uint8) for _ in cams),
        seen=tuple(seen),
    )
    return request, images


def test_a_request_is_completed_through_clips_keeping_seen_pixels(weights):
    backend = load_backend(InpainterBackend.VIEWCRAFTER, weights, RuntimeOptions())
    request, images = _request(targets=5)  # tiny clips hold 3 targets: two clips
    out = backend.inpaint(request, images)
    assert len(out) == 5
    for image, target, seen in zip(out, images.targets, images.seen):
        assert image.shape == target.shape and image.dtype == np.uint8
        assert np.array_equal(image[seen], target[seen])
        assert np.abs(image[~seen].astype(int) - target[~seen]).mean() > 5
    again = backend.inpaint(request, images)
    assert all(np.array_equal(a, b) for a, b in zip(out, again)), "a seed gives the same completion"
    other = backend.inpaint(request.model_copy(update={"seed": 8}), images)
    assert any(not np.array_equal(a, b) for a, b in zip(out, other))


def test_from_random_is_the_tiny_checkpoint_of_the_same_seed(weights):
    loaded = load_backend(InpainterBackend.VIEWCRAFTER, weights, RuntimeOptions())
    random = Backend.from_random("tiny", RuntimeOptions(), seed=3)
    a, b = loaded.model.state_dict(), random.model.state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    request, images = _request(targets=2, steps=None)
    assert all(np.array_equal(x, y) for x, y in zip(loaded.inpaint(request, images), random.inpaint(request, images)))


def test_load_refuses_a_broken_folder_listing_the_problem(weights, tmp_path):
    (tmp_path / "viewcrafter").mkdir()
    with pytest.raises(BackendUnavailable, match="missing weights file"):
        load_backend(InpainterBackend.VIEWCRAFTER, tmp_path, RuntimeOptions())
    with pytest.raises(BackendUnavailable, match="no weights folder"):
        load_backend(InpainterBackend.VIEWCRAFTER, None, RuntimeOptions())


def test_cpu_offload_runs_the_same_sampler(weights):
    plain = Backend.from_random("tiny", RuntimeOptions(), seed=3)
    offloaded = Backend.from_random("tiny", RuntimeOptions(cpu_offload=True), seed=3)
    assert offloaded.model.offload and offloaded.model.execution_device == torch.device("cpu")
    request, images = _request(targets=2, steps=2)
    a, b = plain.inpaint(request, images), offloaded.inpaint(request, images)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
