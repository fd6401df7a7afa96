"""The inpaint protocol: paths stay inside the store, images round-trip, ids follow content."""

from __future__ import annotations

import numpy as np
import pydantic
import pytest
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at
from g4splat_shared.enums import InpainterBackend
from g4splat_shared.inpaint_protocol import (
    CameraSpec,
    InpaintImages,
    InpaintParameters,
    InpaintRequest,
    TargetView,
    content_request_id,
    inpaint_queue,
    read_request_images,
    request_dir,
    resolve_ref,
    write_request_images,
)


def _camera() -> Camera:
    return Camera(
        K=intrinsics_from_fov(20, 10, 70.0),
        width=20,
        height=10,
        world_to_camera=look_at(np.array([1.0, 2.0, 3.0]), np.zeros(3), np.array([0.0, 0.0, 1.0])),
        name="a.png",
    )


def test_camera_spec_round_trips_a_camera():
    camera = _camera()
    back = CameraSpec.model_validate_json(CameraSpec.from_camera(camera).model_dump_json()).to_camera()
    np.testing.assert_allclose(back.K, camera.K)
    np.testing.assert_allclose(back.world_to_camera, camera.world_to_camera)
    assert (back.width, back.height, back.name) == (20, 10, "a.png")


@pytest.mark.parametrize("bad", ["../x.png", "/etc/passwd", "a/../../b", ""])
def test_paths_that_leave_the_store_are_refused(tmp_path, bad):
    with pytest.raises(ValueError):
        resolve_ref(tmp_path, bad)
    with pytest.raises(pydantic.ValidationError):
        InpaintRequest(
            request_id="r",
            job_id="j",
            backend=InpainterBackend.MOCK,
            seed=0,
            targets=[TargetView(image=bad or "x/../..", mask="m.png", camera=CameraSpec.from_camera(_camera()))],
        )


def test_ids_that_are_not_a_single_path_component_are_refused():
    for bad in ("..", "a/b", ".hidden"):
        with pytest.raises(ValueError):
            request_dir("job", bad)


def test_queue_names_follow_the_backend():
    assert inpaint_queue(InpainterBackend.OPENCV) == "inpaint.opencv"
    assert inpaint_queue("see3d") == "inpaint.see3d"


def test_request_images_round_trip_through_the_store(tmp_path):
    rng = np.random.default_rng(4)
    spec = CameraSpec.from_camera(_camera())
    request = InpaintRequest(
        request_id="r1",
        job_id="j1",
        backend=InpainterBackend.MOCK,
        seed=1,
        targets=[TargetView(image="jobs/j1/t0.png", mask="jobs/j1/m0.png", camera=spec)],
    )
    images = InpaintImages(
        references=(),
        targets=(rng.integers(0, 256, (10, 20, 3), dtype=np.uint8),),
        seen=(rng.random((10, 20)) > 0.5,),
    )
    write_request_images(tmp_path, request, images)
    back = read_request_images(tmp_path, request)
    np.testing.assert_array_equal(back.targets[0], images.targets[0])
    np.testing.assert_array_equal(back.seen[0], images.seen[0])


def test_content_request_id_changes_with_any_input():
    image = np.zeros((4, 4, 3), dtype=np.uint8)
    params = InpaintParameters()
    base = content_request_id(InpainterBackend.MOCK, 0, [image], [_camera()], params)
    assert base == content_request_id(InpainterBackend.MOCK, 0, [image.copy()], [_camera()], params)
    changed = image.copy()
    changed[0, 0, 0] = 1
    moved = _camera().with_pose(np.eye(4))
    others = {
        content_request_id(InpainterBackend.OPENCV, 0, [image], [_camera()], params),
        content_request_id(InpainterBackend.MOCK, 1, [image], [_camera()], params),
        content_request_id(InpainterBackend.MOCK, 0, [changed], [_camera()], params),
        content_request_id(InpainterBackend.MOCK, 0, [image], [moved], params),
        content_request_id(InpainterBackend.MOCK, 0, [image], [_camera()], InpaintParameters(opencv_radius_px=9)),
    }
    assert base not in others and len(others) == 5
