from __future__ import annotations

import numpy as np
import pytest
from g4splat_shared.camera import Camera, Distortion, look_at
from g4splat_shared.scene_io.undistort import (
    distort_normalized,
    distort_points,
    undistort_image,
    undistort_normalized,
    undistort_points,
    undistorted_camera,
    undistortion_maps,
)

cv2 = pytest.importorskip("cv2")

BARREL = Distortion(k1=-0.25, k2=0.08, p1=0.002, p2=-0.001)
PINCUSHION = Distortion(k1=0.12, k2=-0.03, p1=-0.001, p2=0.0015, k3=0.01)
TIGHT = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-15)


def make_camera(distortion: Distortion | None, width: int = 320, height: int = 240) -> Camera:
    K = np.array([[260.0, 0.0, 157.3], [0.0, 262.0, 121.8], [0.0, 0.0, 1.0]])
    pose = look_at(np.array([0.5, -2.0, 1.0]), np.zeros(3), np.array([0.0, 0.0, 1.0]))
    return Camera(K=K, width=width, height=height, world_to_camera=pose, name="raw.png",
                  distortion=distortion)


def cv2_raw_pixels(points_world: np.ndarray, cam: Camera) -> np.ndarray:
    """OpenCV's own projection with distortion: the reference for ours."""
    rvec, _ = cv2.Rodrigues(cam.R)
    uv, _ = cv2.projectPoints(points_world.reshape(-1, 1, 3), rvec, cam.t, cam.K,
                              cam.distortion.coefficients())
    return uv.reshape(-1, 2)


def points_in_view(rng: np.random.Generator, cam: Camera, n: int = 500) -> np.ndarray:
    """World points whose raw projections fall inside the image."""
    raw = rng.uniform([0, 0], [cam.width - 1, cam.height - 1], size=(n, 2))
    xy = cv2.undistortPoints(raw.reshape(-1, 1, 2), cam.K, cam.distortion.coefficients(),
                             criteria=TIGHT).reshape(-1, 2)
    depth = rng.uniform(1.0, 6.0, size=(n, 1))
    cam_pts = np.column_stack([xy, np.ones(n)]) * depth
    return (cam_pts - cam.t) @ cam.R


@pytest.mark.parametrize("distortion", [BARREL, PINCUSHION])
def test_distortion_model_matches_opencv(distortion: Distortion) -> None:
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.7, 0.7, size=(200, 2))
    ours = distort_normalized(xy, distortion)
    theirs, _ = cv2.projectPoints(np.column_stack([xy, np.ones(200)]).reshape(-1, 1, 3),
                                  np.zeros(3), np.zeros(3), np.eye(3), distortion.coefficients())
    np.testing.assert_allclose(ours, theirs.reshape(-1, 2), atol=1e-12)
    np.testing.assert_allclose(undistort_normalized(ours, distortion), xy, atol=1e-10)


def test_undistortion_beyond_the_fold_is_nan() -> None:
    # x (1 + k1 x^2) with k1 < 0 peaks at x = 1/sqrt(3 |k1|); larger targets have no preimage.
    folded = undistort_normalized(np.array([[0.5, 0.0], [3.0, 0.0]]), Distortion(k1=-0.5))
    assert np.isfinite(folded[0]).all() and np.isnan(folded[1]).all()


@pytest.mark.parametrize("distortion", [BARREL, PINCUSHION])
def test_undistorted_points_land_on_the_pinhole_projection(distortion: Distortion) -> None:
    rng = np.random.default_rng(1)
    cam = make_camera(distortion)
    world = points_in_view(rng, cam)

    uv = undistort_points(cv2_raw_pixels(world, cam), cam)

    pinhole = undistorted_camera(cam)
    assert pinhole.distortion is None and (pinhole.width, pinhole.height) == (320, 240)
    np.testing.assert_allclose(pinhole.world_to_camera, cam.world_to_camera)
    expected, _ = pinhole.project(world)
    np.testing.assert_allclose(uv, expected, atol=1e-6)
    np.testing.assert_allclose(distort_points(uv, cam), cv2_raw_pixels(world, cam), atol=1e-6)


@pytest.mark.parametrize("distortion", [BARREL, PINCUSHION])
def test_undistorted_camera_keeps_every_pixel_inside_the_raw_image(distortion: Distortion) -> None:
    cam = make_camera(distortion)
    maps = undistortion_maps(cam)
    pinhole = maps.camera

    assert maps.map_x.shape == maps.map_y.shape == (240, 320)
    eps = 1e-3
    assert maps.map_x.min() >= -eps and maps.map_x.max() <= cam.width - 1 + eps
    assert maps.map_y.min() >= -eps and maps.map_y.max() <= cam.height - 1 + eps
    # Tight: the zoom is the smallest that keeps the pixels inside, so one side touches.
    gaps = [maps.map_x.min(), cam.width - 1 - maps.map_x.max(),
            maps.map_y.min(), cam.height - 1 - maps.map_y.max()]
    assert min(gaps) < 1e-2
    # Principal point and aspect ratio are kept.
    assert (pinhole.cx, pinhole.cy) == (cam.cx, cam.cy)
    assert pinhole.fx / pinhole.fy == pytest.approx(cam.fx / cam.fy, rel=1e-12)


def dot_centres(cam: Camera) -> np.ndarray:
    """[M, 2] normalised coordinates of a grid of dots over the view."""
    gx, gy = np.meshgrid(np.linspace(-0.55, 0.55, 9), np.linspace(-0.42, 0.42, 7))
    return np.column_stack([gx.ravel(), gy.ravel()])


def render_dots(normalized: np.ndarray, centres: np.ndarray, sigma: float) -> np.ndarray:
    """Sum of Gaussian dots evaluated at normalised coordinates [..., 2]."""
    d2 = ((normalized[..., None, :] - centres) ** 2).sum(-1)
    return np.exp(-d2 / (2 * sigma**2)).sum(-1)


def centroid(image: np.ndarray, centre: np.ndarray, radius: int = 6) -> np.ndarray:
    u0, v0 = np.round(centre).astype(int)
    patch = image[v0 - radius : v0 + radius + 1, u0 - radius : u0 + radius + 1].astype(np.float64)
    vv, uu = np.mgrid[v0 - radius : v0 + radius + 1, u0 - radius : u0 + radius + 1]
    w = np.clip(patch - np.median(patch), 0, None)
    return np.array([(w * uu).sum() / w.sum(), (w * vv).sum() / w.sum()])


@pytest.mark.parametrize("distortion", [BARREL, PINCUSHION])
def test_undistorted_image_puts_dots_where_the_pinhole_model_does(distortion: Distortion) -> None:
    cam = make_camera(distortion)
    centres = dot_centres(cam)
    sigma = 1.8 / cam.fx
    # Synthesise the raw photo: each raw pixel shows the pattern at its undistorted ray,
    # found by OpenCV (independently of our Newton inversion).
    v, u = np.mgrid[0 : cam.height, 0 : cam.width]
    raw_px = np.stack([u.ravel(), v.ravel()], axis=1).astype(np.float64)
    rays = cv2.undistortPoints(raw_px.reshape(-1, 1, 2), cam.K, distortion.coefficients(),
                               criteria=TIGHT).reshape(cam.height, cam.width, 2)
    raw = (255.0 * render_dots(rays, centres, sigma)).clip(0, 255).astype(np.uint8)
    raw_rgb = np.repeat(raw[..., None], 3, axis=2)

    out, pinhole = undistort_image(raw_rgb, cam)

    assert out.shape == raw_rgb.shape and out.dtype == np.uint8
    np.testing.assert_array_equal(out[..., 0], out[..., 2])
    expected = centres * [pinhole.fx, pinhole.fy] + [pinhole.cx, pinhole.cy]
    inside = ((expected > 8) & (expected < [cam.width - 9, cam.height - 9])).all(axis=1)
    assert inside.sum() >= 30
    errors = [np.linalg.norm(centroid(out[..., 0], c) - c) for c in expected[inside]]
    assert max(errors) < 0.1
    # Without undistortion the same dots are off by pixels near the border.
    raw_errors = [np.linalg.norm(centroid(raw, c) - c) for c in expected[inside]]
    assert max(raw_errors) > 1.0


def test_camera_without_distortion_is_returned_unchanged() -> None:
    image = np.zeros((240, 320), np.float32)
    for distortion in (None, Distortion()):
        cam = make_camera(distortion)
        out, pinhole = undistort_image(image, cam)
        assert out is image and pinhole.distortion is None
        np.testing.assert_array_equal(pinhole.K, cam.K)
        uv = np.array([[1.0, 2.0]])
        np.testing.assert_array_equal(undistort_points(uv, cam), uv)


def test_float_and_grey_images_keep_their_layout() -> None:
    cam = make_camera(BARREL)
    image = np.random.default_rng(2).random((240, 320)).astype(np.float32)
    out, _ = undistort_image(image, cam)
    assert out.shape == (240, 320) and out.dtype == np.float32
    assert 0.0 <= out.min() and out.max() <= 1.0


def test_size_mismatch_is_an_error() -> None:
    with pytest.raises(ValueError, match="320x240"):
        undistort_image(np.zeros((100, 100, 3), np.uint8), make_camera(BARREL))
