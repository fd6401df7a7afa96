"""The whole planes chain on an analytic box room: masks, global planes, fits, depth, exports."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from g4splat_shared.scene_io.ply import read_vertex_ply

from fixtures import box_room
from g4splat.planes import export
from g4splat.planes.config import PlanesConfig
from g4splat.planes.plane_depth import DepthSource
from g4splat.planes.ransac_fit import Plane
from g4splat.planes.scene_planes import PlaneView, detect_planes, fit_scene_planes, support_area, view_plane_depth
from g4splat.planes.segmentation import make_segmenter

W, H = 160, 120


def box_normals(cam, depth):
    """Camera-frame normals of the box room's faces (facing inward, so toward the camera)."""
    points = cam.unproject_depth(depth.astype(np.float64))
    distance = np.concatenate([np.abs(points - box_room.LO), np.abs(box_room.HI - points)], axis=-1)
    face = distance.argmin(-1)
    normals = np.zeros(points.shape)
    rows, cols = np.indices(face.shape)
    normals[rows, cols, face % 3] = np.where(face < 3, 1.0, -1.0)
    return (normals @ cam.R.T).astype(np.float32)


def box_views(noise: float = 0.0, seed: int = 0):
    rng = np.random.default_rng(seed)
    views, truth = [], {}
    for cam in box_room.orbit_cameras(5, W, H):
        rgb, depth = box_room.render(cam)
        truth[cam.name] = depth
        noisy = depth * (1.0 + noise * rng.normal(size=depth.shape)).astype(np.float32)
        views.append(
            PlaneView(
                name=cam.name,
                camera=cam,
                image=(rgb * 255).astype(np.uint8),
                depth=noisy,
                normals=box_normals(cam, depth),
                visible_views=np.full(depth.shape, 2),
                initial_depth=depth * 0.5 + 0.1,
            )
        )
    return views, truth


@pytest.fixture(scope="module")
def fitted_box():
    views, truth = box_views(noise=0.003)
    config = PlanesConfig()
    segmenter = make_segmenter(config)
    masks = {v.name: detect_planes(v, segmenter, config, seed=0) for v in views}
    planes = fit_scene_planes(views, masks, config, unit_scale=1.0, seed=0)
    return views, truth, config, masks, planes


def test_planes_of_the_box_are_its_faces(fitted_box):
    views, _, _, masks, planes = fitted_box
    assert all(m.count >= 1 for m in masks.values()) and sum(m.count for m in masks.values()) >= 10
    faces = [(axis, value) for axis in range(3) for value in (box_room.LO[axis], box_room.HI[axis])]
    for p in planes.planes:
        assert p.fitted
        axis = int(np.argmax(np.abs(p.plane.normal)))
        assert abs(p.plane.normal[axis]) > 0.999
        # n . x = d with n = +-e_axis: the plane is x_axis = d * sign.
        position = p.plane.offset * np.sign(p.plane.normal[axis])
        assert min(abs(position - v) for a, v in faces if a == axis) < 0.01
    assert any(len(p.views) >= 3 for p in planes.planes), "a wall seen by several views is one plane"


def test_plane_depth_removes_the_noise_of_the_input_depth(fitted_box):
    views, truth, config, masks, planes = fitted_box
    for view in views:
        out = view_plane_depth(view, masks[view.name], planes, config)
        on_plane = out.source == DepthSource.PLANE
        assert on_plane.mean() > 0.5
        err_in = np.abs(view.depth - truth[view.name])[on_plane].mean()
        err_out = np.abs(out.depth - truth[view.name])[on_plane].mean()
        assert err_out < 0.2 * err_in
        assert not np.any(out.depth == 0)
        # Every pixel is seen by two views here: the rest keeps the input depth.
        assert np.all(out.source[~on_plane & np.isfinite(view.depth)] == DepthSource.CHART)


def test_adding_views_keeps_plane_ids(fitted_box):
    views, _, config, masks, planes = fitted_box
    first = fit_scene_planes(views[:3], masks, config, unit_scale=1.0, seed=0)
    grown = fit_scene_planes(views, masks, config, unit_scale=1.0, seed=0, previous=first.membership.state())
    for old in first.planes:
        new = next(p for p in grown.planes if p.id == old.id)
        assert set(old.members) <= set(new.members)
        assert new.plane.normal @ old.plane.normal > 0.999
    assert grown.membership.next_id >= first.membership.next_id


def test_exports(fitted_box, tmp_path):
    views, _, config, masks, planes = fitted_box
    export.write_planes_json(tmp_path, planes)
    doc = json.loads((tmp_path / "planes.json").read_text())
    assert len(doc["planes"]) == len(planes.planes) and doc["unit_scale"] == 1.0
    for entry, p in zip(doc["planes"], planes.planes):
        assert entry["id"] == p.id and entry["members"] == [[m.view, m.local_id] for m in p.members]
        assert abs(np.linalg.norm(entry["normal"]) - 1.0) < 1e-5 and entry["area"] > 0 and entry["inliers"] > 0
        centroid = np.array(entry["centroid"])
        assert abs(np.dot(entry["normal"], centroid) - entry["offset"]) < 1e-3
    depths = {v.name: view_plane_depth(v, masks[v.name], planes, config) for v in views}
    cloud = export.plane_points(views, masks, depths, planes)
    points, colours = cloud.points, cloud.colours
    assert np.allclose(np.linalg.norm(cloud.normals, axis=1), 1.0)
    export.write_points_ply(tmp_path / "planes_points.ply", points, colours)
    columns = read_vertex_ply(tmp_path / "planes_points.ply")
    assert list(columns) == ["x", "y", "z", "red", "green", "blue"] and len(columns["x"]) == len(points) > 1000
    assert box_room.distance_to_surface(points).max() < 0.02
    export.write_overlays(tmp_path, views, masks, planes)
    from PIL import Image

    picture = np.asarray(Image.open(tmp_path / f"{views[0].name[:-4]}.overlay.png"))
    assert picture.shape == (H, W, 3) and not np.array_equal(picture, views[0].image)
    export.write_points_preview(tmp_path / "preview.png", cloud, [v.camera for v in views])
    preview = np.asarray(Image.open(tmp_path / "preview.png"))
    assert (preview != 255).any(axis=-1).mean() > 0.1, "the points cover the picture"


def test_support_area_of_a_square():
    plane = Plane(normal=np.array([0.0, 0.0, 1.0]), offset=1.0, centroid=np.array([0.0, 0.0, 1.0]))
    g = np.stack(np.meshgrid(np.linspace(0, 1.999, 400), np.linspace(0, 0.999, 200)), -1).reshape(-1, 2)
    points = np.concatenate([g, np.ones((len(g), 1))], axis=1)
    assert support_area(points, plane, cell=0.02) == pytest.approx(2.0, rel=0.05)


def test_interpolated_depth_never_feeds_a_fit():
    views, truth = box_views()
    config = PlanesConfig()
    segmenter = make_segmenter(config)
    masks = {v.name: detect_planes(v, segmenter, config, seed=0) for v in views}
    # The right half of every view's depth is wrong (a chart's filled hole), and flagged so.
    corrupted = []
    for v in views:
        wrong = v.depth.copy()
        wrong[:, W // 2 :] *= 1.3
        observed = np.ones(wrong.shape, bool)
        observed[:, W // 2 :] = False
        corrupted.append(replace(v, depth=wrong, observed=observed))
    planes = fit_scene_planes(corrupted, masks, config, unit_scale=1.0, seed=0)
    corrected = 0
    for view in corrupted:
        out = view_plane_depth(view, masks[view.name], planes, config)
        on_plane = (out.source == DepthSource.PLANE) & np.isfinite(truth[view.name])
        on_plane[:, : W // 2] = False
        # Plane depth replaces the wrong half with the surface fitted on the observed half.
        assert np.all(np.abs(out.depth - truth[view.name])[on_plane] < 0.02)
        corrected += int(on_plane.sum())
    assert corrected > 0.2 * len(corrupted) * H * W / 2


def test_unit_scale_comes_from_the_poses_stage_scene_frame(tmp_path):
    from g4splat.planes.publish import scene_unit_scale
    from g4splat.poses.up_and_scale import ScaleSource, SceneFrame, UpSource

    views, _ = box_views()
    scale = float(np.random.default_rng().uniform(0.2, 5.0))
    frame = SceneFrame(
        up=np.array([0.0, 0.0, 1.0]),
        units_per_metre=scale,
        up_source=UpSource.CAMERA_UP,
        scale_source=ScaleSource.MEDIAN_DEPTH,
        median_depth=2.0 * scale,
        camera_extent=1.0,
    )
    frame.save(tmp_path)
    assert scene_unit_scale(tmp_path, tmp_path, views, assumed_view_depth=2.5) == pytest.approx(scale)
    # Without a job frame, the views' median depth over the assumed room depth.
    other = tmp_path / "bare"
    other.mkdir()
    median = np.median(np.concatenate([v.depth[np.isfinite(v.depth) & (v.depth > 0)] for v in views]))
    assert scene_unit_scale(other, other, views, assumed_view_depth=2.5) == pytest.approx(median / 2.5)
