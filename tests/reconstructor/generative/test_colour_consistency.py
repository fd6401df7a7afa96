"""Colour consistency on an analytic wall: views with different colour casts made to agree."""

from __future__ import annotations

import numpy as np
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at

from g4splat.generative.colour_consistency import consistent_colours, correspondence, plane_sources

W, H = 64, 48
WALL_Z = 3.0
PLANE_ID = 5


def camera(x: float, z: float, name: str, width: int = W, height: int = H) -> Camera:
    eye = np.array([x, 0.0, z])
    w2c = look_at(eye, eye + np.array([0.0, 0.0, 1.0]), np.array([0.0, -1.0, 0.0]))
    return Camera(intrinsics_from_fov(width, height, 70.0), width, height, w2c, name=name)


def wall_view(cam: Camera, cast: tuple[float, float, float]):
    """(image, depth, global labels) of the wall z = WALL_Z: a smooth pattern times `cast`; the
    patch |x| < 0.8, |y| < 0.6 is plane PLANE_ID, the rest no plane."""
    depth = np.full((cam.height, cam.width), WALL_Z - cam.center[2])
    points = cam.unproject_depth(depth)
    x, y = points[..., 0], points[..., 1]
    base = np.stack([120 + 60 * np.sin(2 * x), 120 + 60 * np.cos(3 * y), 120 + 40 * np.sin(x + y)], -1)
    image = np.clip(base * np.array(cast), 0, 255).round().astype(np.uint8)
    labels = np.where((np.abs(x) < 0.8) & (np.abs(y) < 0.6), PLANE_ID, -1)
    return image, depth, labels


def lent(receiver: Camera, depth: np.ndarray, lender: tuple) -> tuple[np.ndarray, np.ndarray]:
    """Where `receiver`'s pixels see the lender view, and the lender's colours there."""
    image, lender_depth, cam = lender
    match = correspondence(depth, receiver, image, lender_depth, cam, 0.1)
    return match.consistent, match.colour


CAST_A = (1.0, 0.8, 0.8)
CAST_B = (0.7, 1.0, 0.9)


def two_generated():
    # B is first in the order but sees only part of the plane patch; A sees all of it.
    cam_b, cam_a = camera(2.0, 0.0, "b"), camera(0.0, 0.0, "a")
    return (cam_b, *wall_view(cam_b, CAST_B)), (cam_a, *wall_view(cam_a, CAST_A))


def test_plane_source_is_the_view_with_most_pixels():
    labels = [np.full((4, 4), -1), np.full((4, 4), 2), np.full((4, 4), 2)]
    labels[1][0, 0] = 7
    labels[2][:2] = 7
    assert plane_sources(labels) == {2: 1, 7: 2}, "ties go to the earlier view"


def test_correspondence_rejects_occluded_points():
    cam_a, cam_b = camera(0.0, 0.0, "a"), camera(0.5, 0.0, "b")
    image_b, depth_b, _ = wall_view(cam_b, CAST_B)
    _, depth_a, _ = wall_view(cam_a, CAST_A)
    occluded = depth_b.copy()
    occluded[:, : W // 2] = 1.0  # something in front of the wall in b's left half
    free = correspondence(depth_a, cam_a, image_b, depth_b, cam_b, 0.1).consistent
    blocked = correspondence(depth_a, cam_a, image_b, occluded, cam_b, 0.1).consistent
    assert free.sum() > 0.5 * W * H and 0 < blocked.sum() < 0.75 * free.sum()
    assert not (blocked & ~free).any()


def test_both_generated_views_carry_the_plane_colours_of_the_fuller_view():
    (cam_b, img_b, depth_b, lab_b), (cam_a, img_a, depth_a, lab_a) = two_generated()
    assert (lab_a == PLANE_ID).sum() > (lab_b == PLANE_ID).sum() > 0
    out_b, out_a = consistent_colours(
        [img_b, img_a], [depth_b, depth_a], [cam_b, cam_a], [lab_b, lab_a], [np.zeros((H, W), bool)] * 2,
        reference_images=[], reference_depths=[], reference_cameras=[],
    )  # fmt: skip
    on_plane_a = lab_a == PLANE_ID
    assert np.array_equal(out_a[on_plane_a], img_a[on_plane_a]), "the source keeps its plane colours"
    sees_a, colour_a = lent(cam_b, depth_b, (img_a, depth_a, cam_a))
    plane_b = (lab_b == PLANE_ID) & sees_a
    assert plane_b.sum() > 100
    assert np.abs(out_b[plane_b].astype(float) - colour_a[plane_b]).max() <= 1.0
    assert np.abs(out_b[plane_b].astype(float) - img_b[plane_b]).mean() > 20, "b's cast is gone"
    # Off the plane, the earlier generated view (b) lends its colours to a.
    sees_b, colour_b = lent(cam_a, depth_a, (out_b, depth_b, cam_b))
    off_a = ~on_plane_a & sees_b
    assert off_a.sum() > 50
    assert np.abs(out_a[off_a].astype(float) - colour_b[off_a]).max() <= 1.0
    # b's own non-plane pixels: nobody earlier sees them, they keep b's colours.
    assert np.array_equal(out_b[lab_b < 0], img_b[lab_b < 0])


def test_an_input_photo_wins_outside_planes_and_on_seen_pixels():
    (cam_b, img_b, depth_b, lab_b), (cam_a, img_a, depth_a, lab_a) = two_generated()
    cam_p = camera(-1.0, 1.0, "photo.png", 80, 60)
    img_p, depth_p, _ = wall_view(cam_p, (1.0, 1.0, 1.0))
    seen_b = np.zeros((H, W), bool)
    seen_b[: H // 2] = True
    out_b, out_a = consistent_colours(
        [img_b, img_a], [depth_b, depth_a], [cam_b, cam_a], [lab_b, lab_a], [seen_b, np.zeros((H, W), bool)],
        reference_images=[img_p], reference_depths=[depth_p], reference_cameras=[cam_p],
    )  # fmt: skip
    for out, depth, labels, cam in ((out_b, depth_b, lab_b, cam_b), (out_a, depth_a, lab_a, cam_a)):
        sees_p, colour_p = lent(cam, depth, (img_p, depth_p, cam_p))
        off = (labels < 0) & sees_p
        assert off.sum() > 50
        assert np.abs(out[off].astype(float) - colour_p[off]).max() <= 1.0, "the photo's colours"
    # b's seen plane pixels: only a photo may recolour them (the plane's source, a, may not);
    # where no photo sees them they keep the render.
    sees_p, colour_p = lent(cam_b, depth_b, (img_p, depth_p, cam_p))
    kept = seen_b & (lab_b == PLANE_ID) & ~sees_p
    assert kept.sum() > 20 and np.array_equal(out_b[kept], img_b[kept])
    by_photo = seen_b & (lab_b == PLANE_ID) & sees_p
    assert by_photo.sum() > 20 and np.abs(out_b[by_photo].astype(float) - colour_p[by_photo]).max() <= 1.0
    sees_a, colour_a = lent(cam_b, depth_b, (img_a, depth_a, cam_a))
    moved = ~seen_b & (lab_b == PLANE_ID) & sees_a
    assert moved.sum() > 50 and np.abs(out_b[moved].astype(float) - colour_a[moved]).max() <= 1.0
    # Off the plane where no photo looks, b (the first generated view) keeps its colours.
    alone = (lab_b < 0) & ~sees_p
    assert alone.sum() > 20 and np.array_equal(out_b[alone], img_b[alone])


def test_a_photo_can_be_a_plane_source():
    (cam_b, img_b, depth_b, lab_b), (cam_a, img_a, depth_a, lab_a) = two_generated()
    cam_p = camera(0.0, -1.0, "photo.png", 128, 96)
    img_p, depth_p, lab_p = wall_view(cam_p, (1.0, 1.0, 1.0))
    assert (lab_p == PLANE_ID).sum() > (lab_a == PLANE_ID).sum()
    _, out_a = consistent_colours(
        [img_b, img_a], [depth_b, depth_a], [cam_b, cam_a], [lab_b, lab_a], [np.zeros((H, W), bool)] * 2,
        reference_images=[img_p], reference_depths=[depth_p], reference_cameras=[cam_p], reference_labels=[lab_p],
    )  # fmt: skip
    sees_p, colour_p = lent(cam_a, depth_a, (img_p, depth_p, cam_p))
    plane_a = (lab_a == PLANE_ID) & sees_p
    assert plane_a.sum() > 100 and np.abs(out_a[plane_a].astype(float) - colour_p[plane_a]).max() <= 1.0
