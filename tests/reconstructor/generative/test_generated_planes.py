"""Generated views joining the global planes of the analytic box room."""

from __future__ import annotations

import json

import numpy as np
import pytest
from g4splat_shared.camera import look_at
from g4splat_shared.enums import Method, Preset

from fixtures import box_room
from g4splat.charts.chart_set import Chart, ChartSet
from g4splat.config import PipelineConfig
from g4splat.depth_init.align import AlignedDepth
from g4splat.depth_init.backend import DepthEstimate, DepthKind
from g4splat.depth_init.files import InitialDepth, InitialDepths
from g4splat.generative.generated_planes import (
    GENERATED_VISIBLE_VIEWS,
    generated_plane_view,
    global_labels,
    planes_with_generated,
    saved_global_labels,
)
from g4splat.generative.new_view_depth import depth_normals
from g4splat.job.context import JobContext
from g4splat.planes.config import PlanesConfig
from g4splat.planes.files import load_plane_depths, membership_path
from g4splat.planes.global_planes import SavedMembership
from g4splat.planes.plane_depth import DepthSource
from g4splat.planes.stage import PlanesStage
from g4splat.poses.views import PosedView, PosedViews

W, H = 160, 120
FACES = [(axis, value) for axis in range(3) for value in (box_room.LO[axis], box_room.HI[axis])]


def job_after_planes(root):
    """A job folder where poses, charts (the exact depth) and depth_init exist and the planes
    stage has run on the box room's five orbit views."""
    out, scene = root / "out", root / "scene"
    scene.mkdir(parents=True)
    (scene / "scene.json").write_text(json.dumps({"scale": "metres"}))
    cams = box_room.orbit_cameras(5, W, H)
    depths = box_room.write_images(scene / "images", cams)
    PosedViews(train=tuple(PosedView(c, scene / "images" / c.name) for c in cams), test=()).save(out)
    charts, initial = [], []
    for cam in cams:
        depth = depths[cam.name]
        ones = np.ones(depth.shape, np.float32)
        charts.append(
            Chart(cam, depth, np.nan_to_num(depth_normals(depth, cam)), 0 * ones, ones, ones.astype(np.int32), ones > 0)
        )
        estimate = DepthEstimate(values=depth, kind=DepthKind.DEPTH, confidence=ones)
        initial.append(InitialDepth(cam.name, estimate, AlignedDepth(depth, ones, None)))
    ChartSet(tuple(charts)).save(out)
    InitialDepths("exact", tuple(initial)).save(out)
    ctx = JobContext(scene, out, PipelineConfig(), Method.PM, Preset.TEST, seed=0)
    PlanesStage().run(ctx)
    return out, cams


def generated_view(name, eye, look_angle):
    cam = box_room.orbit_cameras(1, W, H)[0]
    eye = np.asarray(eye, dtype=float)
    target = eye + np.array([np.cos(look_angle), np.sin(look_angle), -0.2])
    cam = cam.with_pose(look_at(eye, target, np.array([0.0, 0.0, 1.0])))
    rgb, depth = box_room.render(cam)
    return generated_plane_view(name, cam, (rgb * 255 + 0.5).astype(np.uint8), depth, depth_normals(depth, cam))


def face_id(labels, cam, depth, face):
    """The global plane id most of a face's pixels carry in a view (None: the view misses it)."""
    axis, value = face
    points = cam.unproject_depth(depth.astype(np.float64))
    on_face = np.abs(points[..., axis] - value) < 1e-3
    ids = labels[on_face & (labels >= 0)]
    if on_face.sum() < 0.05 * on_face.size or len(ids) < 0.5 * on_face.sum():
        return None
    values, counts = np.unique(ids, return_counts=True)
    return int(values[np.argmax(counts)])


@pytest.fixture(scope="module")
def grown(tmp_path_factory):
    out, cams = job_after_planes(tmp_path_factory.mktemp("job"))
    before = SavedMembership.load(membership_path(out))
    planes_before = json.loads((out / "planes.json").read_text())
    old_wall = generated_view("loop1_000", (0.3, -0.2, 1.3), 0.15)  # the +x wall the photos show
    new_wall = generated_view("loop1_001", (0.0, 0.0, 1.2), np.pi + 0.2)  # the -x wall nobody saw
    result = planes_with_generated(out, [old_wall, new_wall], PlanesConfig(), seed=0)
    return out, cams, before, planes_before, (old_wall, new_wall), result


def test_generated_plane_view_marks_valid_depth_multi_view():
    view = generated_view("loop1_000", (0.3, -0.2, 1.3), 0.15)
    assert view.initial_depth is None and view.observed is None
    assert np.all(view.visible_views[np.isfinite(view.depth)] == GENERATED_VISIBLE_VIEWS)


def test_global_labels_maps_local_ids():
    labels = np.array([[0, 1, -1], [2, 1, 0]], dtype=np.int16)
    assert global_labels(labels, {0: 7, 1: 3}).tolist() == [[7, 3, -1], [-1, 3, 7]]


def test_a_generated_view_on_a_known_wall_joins_its_id_and_a_new_wall_gets_a_new_one(grown):
    out, cams, before, planes_before, (old_wall, new_wall), _ = grown
    truth = {c.name: box_room.render(c)[1] for c in cams}
    train_ids = {}
    for cam in cams:
        labels = saved_global_labels(out, cam.name)
        for face in FACES:
            gid = face_id(labels, cam, truth[cam.name], face)
            if gid is not None:
                train_ids.setdefault(face, gid)
    plus_x = (0, box_room.HI[0])
    minus_x = (0, box_room.LO[0])
    assert plus_x in train_ids and minus_x not in train_ids
    old_labels = saved_global_labels(out, old_wall.name)
    assert face_id(old_labels, old_wall.camera, old_wall.depth, plus_x) == train_ids[plus_x]
    new_id = face_id(saved_global_labels(out, new_wall.name), new_wall.camera, new_wall.depth, minus_x)
    assert new_id is not None and new_id >= before.next_id
    doc = json.loads((out / "planes.json").read_text())
    plane = next(p for p in doc["planes"] if p["id"] == new_id)
    assert plane["fitted"] and abs(plane["normal"][0]) > 0.99
    assert abs(plane["offset"] * np.sign(plane["normal"][0]) - box_room.LO[0]) < 0.02
    assert new_wall.name in plane["views"]


def test_old_plane_ids_keep_their_members_and_geometry(grown):
    out, _, before, planes_before, _, _ = grown
    after = SavedMembership.load(membership_path(out))
    assert after.next_id > before.next_id
    holder = {(m.view, m.local_id): gid for gid, refs in after.members.items() for m in refs}
    doc = {p["id"]: p for p in json.loads((out / "planes.json").read_text())["planes"]}
    kept = 0
    for old in planes_before["planes"]:
        # An old plane keeps its id, or a generated view bridged it to an older plane of the
        # same surface, which then holds all its members: ids never move to a younger plane.
        ids = {holder[tuple(m)] for m in old["members"]}
        assert len(ids) == 1
        gid = ids.pop()
        assert gid <= old["id"]
        kept += gid == old["id"]
        if old["fitted"]:
            assert np.dot(old["normal"], doc[gid]["normal"]) > 0.999
            assert abs(old["offset"] - doc[gid]["offset"]) < 0.02
    assert kept >= len(planes_before["planes"]) // 2


def test_generated_plane_depth_is_published_and_returned(grown):
    out, cams, _, _, (old_wall, new_wall), result = grown
    assert set(result) == {old_wall.name, new_wall.name}
    published = load_plane_depths(out)
    assert set(published) == {c.name for c in cams} | set(result)
    index = json.loads((out / "work" / "planes" / "planes_index.json").read_text())
    assert [e.get("generated", False) for e in index["views"]] == [False] * len(cams) + [True, True]
    for view in (old_wall, new_wall):
        maps = result[view.name]
        assert np.array_equal(maps.labels, published[view.name].labels)
        on_plane = maps.source == DepthSource.PLANE
        assert on_plane.mean() > 0.5 and not np.any(maps.depth == 0)
        assert np.all(maps.curvature[on_plane] == 0)
        error = np.abs(maps.depth - view.depth)[on_plane] / view.depth[on_plane]
        assert np.median(error) < 0.01
    assert (out / "work" / "planes" / "loop1_001.overlay.png").is_file()


def test_calling_again_keeps_every_id(grown):
    out, _, _, _, views, _ = grown
    first = SavedMembership.load(membership_path(out))
    planes_with_generated(out, list(views), PlanesConfig(), seed=0)
    again = SavedMembership.load(membership_path(out))
    assert again.members == first.members and again.next_id == first.next_id


def test_generated_names_must_differ_from_training_names(grown):
    out, cams, _, _, (old_wall, _), _ = grown
    from dataclasses import replace

    with pytest.raises(ValueError, match="training view names"):
        planes_with_generated(out, [replace(old_wall, name=cams[0].name)], PlanesConfig(), seed=0)
