from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at
from g4splat_shared.enums import Method, Preset

from fixtures import box_room
from g4splat.config import resolve_config
from g4splat.core.errors import UserError
from g4splat.job.context import JobContext
from g4splat.poses.stage import PosesStage
from g4splat.poses.views import PosedView, PosedViews, downscaled, evenly_spaced, spread_views


def camera_at(eye, yaw: float, name: str) -> Camera:
    target = np.asarray(eye) + [np.cos(yaw), np.sin(yaw), 0.0]
    return Camera(intrinsics_from_fov(64, 48, 60.0), 64, 48, look_at(eye, target, [0.0, 0.0, 1.0]), name=name)


def test_spread_views_takes_one_camera_per_cluster():
    rng = np.random.default_rng(0)
    cams = []
    for cluster, (centre, yaw) in enumerate([((0, 0, 1), 0.0), ((3, 0, 1), 1.5), ((0, 3, 1), 3.0)]):
        for k in range(4):
            cams.append(camera_at(np.add(centre, rng.normal(0, 0.01, 3)), yaw + rng.normal(0, 0.01), f"{cluster}_{k}"))
    order = rng.permutation(len(cams))
    shuffled = [cams[i] for i in order]
    picked = spread_views(shuffled, 3)
    assert len(set(picked)) == 3
    assert sorted(shuffled[i].name[0] for i in picked) == ["0", "1", "2"]
    assert spread_views(shuffled, 3) == picked, "deterministic"
    assert sorted(spread_views(shuffled, 12)) == list(range(12))
    with pytest.raises(ValueError):
        spread_views(shuffled, 13)


def test_spread_views_separates_directions_from_one_spot():
    cams = [camera_at((0, 0, 1), yaw, f"{i}") for i, yaw in enumerate(np.linspace(0, 0.2, 5).tolist() + [3.0])]
    assert 5 in spread_views(cams, 2)


def test_evenly_spaced_and_downscaled():
    assert evenly_spaced(list(range(10)), 3) == [0, 4, 9]
    assert evenly_spaced(list(range(5)), 3) == [0, 2, 4]
    assert evenly_spaced([1, 2], None) == [1, 2] and evenly_spaced([1, 2], 0) == []
    cam = camera_at((0, 0, 1), 0.0, "a")
    half = downscaled(cam, 2.0)
    assert (half.width, half.height) == (32, 24) and half.fx == pytest.approx(cam.fx / 2)
    assert downscaled(cam, 1.0) is cam


def test_posed_views_round_trip(tmp_path):
    views = PosedViews(
        train=(PosedView(camera_at((0, 0, 1), 0.3, "a.png"), tmp_path / "a.png"),),
        test=(PosedView(camera_at((1, 0, 1), 0.1, "b.jpg"), tmp_path / "b.jpg"),),
    )
    views.save(tmp_path)
    back = PosedViews.load(tmp_path)
    assert [v.name for v in back.train] == ["a.png"] and back.test[0].stem == "b"
    np.testing.assert_allclose(back.train[0].camera.world_to_camera, views.train[0].camera.world_to_camera)
    np.testing.assert_allclose(back.test[0].camera.K, views.test[0].camera.K)
    assert back.test[0].image_path == tmp_path / "b.jpg"


@pytest.fixture(scope="module")
def small_scene(tmp_path_factory):
    return box_room.write_scene(tmp_path_factory.mktemp("scene"), count=12, width=32, height=24, train=4)


def run_poses(scene, out, **poses) -> tuple[dict, PosedViews, JobContext]:
    ctx = JobContext(
        scene_dir=scene,
        out_dir=out,
        config=resolve_config(Preset.TEST, {"poses": poses}),
        method=Method.TWO_DGS,
        preset=Preset.TEST,
        seed=0,
    )
    summary = PosesStage().run(ctx)
    return summary, PosedViews.load(out), ctx


def test_split_json_decides_by_default(small_scene, tmp_path):
    split = json.loads((small_scene / "split.json").read_text())
    summary, views, _ = run_poses(small_scene, tmp_path)
    assert [v.name for v in views.train] == split["train"] == summary["train_views"]
    assert [v.name for v in views.test] == split["test"]
    assert all(v.image_path == small_scene / "images" / v.name for v in views.train)

    _, capped, _ = run_poses(small_scene, tmp_path / "capped", max_test_views=3)
    assert len(capped.test) == 3 and {v.name for v in capped.test} <= set(split["test"])


def test_views_n_uses_split_n_json_when_present(small_scene, tmp_path):
    scene = tmp_path / "scene"
    shutil.copytree(small_scene, scene)
    (scene / "split-2.json").write_text(json.dumps({"train": ["frame_001.png", "frame_007.png"], "test": ["frame_003.png"]}))
    _, views, _ = run_poses(scene, tmp_path / "out", views=2)
    assert [v.name for v in views.train] == ["frame_001.png", "frame_007.png"]
    assert [v.name for v in views.test] == ["frame_003.png"]


def test_views_n_without_split_n_picks_spread_views_outside_the_test_set(small_scene, tmp_path):
    split = json.loads((small_scene / "split.json").read_text())
    _, views, _ = run_poses(small_scene, tmp_path, views=3)
    names = [v.name for v in views.train]
    assert len(names) == 3 and not set(names) & set(split["test"])
    assert [v.name for v in views.test] == split["test"]
    with pytest.raises(UserError, match="more views"):
        run_poses(small_scene, tmp_path / "too_many", views=len(split["train"]) + 1)


def test_views_n_without_any_split_holds_out_the_rest(small_scene, tmp_path):
    scene = tmp_path / "scene"
    shutil.copytree(small_scene, scene)
    (scene / "split.json").unlink()
    _, views, _ = run_poses(scene, tmp_path / "out", views=4)
    assert len(views.train) == 4 and len(views.test) == 8
    assert not {v.name for v in views.train} & {v.name for v in views.test}


def test_an_unreadable_scene_is_a_user_error(tmp_path):
    with pytest.raises(UserError, match="cannot read scene"):
        run_poses(tmp_path / "missing", tmp_path / "out")
