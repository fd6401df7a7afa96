"""A generated scene end to end: written by the CLI, read back through the scene contract."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
from g4splat_shared.scene_io import load_scene, read_split

from g4splat.cli import main
from g4splat.synth.config import RoomKind, SynthConfig
from g4splat.synth.generator import generate_scene

WIDTH, HEIGHT, VIEWS = 96, 72, 100


@pytest.fixture(scope="module")
def scene_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("synth") / "living-1"
    argv = ["scene", "synth", "--out", str(root), "--seed", "1", "--kind", "living"]
    argv += ["--views", str(VIEWS), "--width", str(WIDTH), "--height", str(HEIGHT)]
    assert main(argv) == 0
    return root


@pytest.fixture(scope="module")
def gt_mesh(scene_root):
    mesh = o3d.io.read_triangle_mesh(str(scene_root / "gt" / "mesh.ply"))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    return mesh, scene


def test_folder_follows_the_scene_contract(scene_root):
    scene = load_scene(scene_root)
    names = [f"{i:04d}.png" for i in range(VIEWS)]
    assert scene.image_names == names
    assert sorted(scene.cameras) == names
    assert scene.read_image("0042.png").shape == (HEIGHT, WIDTH, 3)
    assert scene.read_gt_depth("0042.png").shape == (HEIGHT, WIDTH)
    normals = np.load(scene_root / "gt" / "normals" / "0042.npy")
    assert normals.shape == (HEIGHT, WIDTH, 3)
    assert scene.gt_mesh_path is not None
    assert scene.points is None or len(scene.points) == 0, "ground-truth points must not leak"
    meta = scene.metadata
    assert meta["kind"] == "living" and meta["seed"] == 1
    assert meta["scale"] == "metres" and meta["up"] == [0, 0, 1]
    assert meta["generator"] == "g4splat scene synth"
    low, high = np.array(meta["bounds"])
    assert np.all(high - low > [3.0, 3.0, 2.5])
    assert 8 <= len(meta["objects"]) <= 15


def test_splits_follow_the_paper_protocol(scene_root):
    splits = {n: read_split(scene_root / f"split-{n}.json") for n in (5, 10, 15)}
    for n, split in splits.items():
        assert len(split.train) == n
        assert len(split.test) == 85
        assert set(split.train).isdisjoint(split.test)
        assert set(split.train) | set(split.test) <= {f"{i:04d}.png" for i in range(VIEWS)}
    assert set(splits[5].train) < set(splits[10].train) < set(splits[15].train)
    assert splits[5].test == splits[10].test == splits[15].test
    assert load_scene(scene_root).split == splits[5]


def test_intrinsics_are_realistic(scene_root):
    camera = load_scene(scene_root).cameras["0000.png"]
    fov_x, _ = camera.fov_degrees()
    assert 60.0 <= fov_x <= 70.0
    assert abs(camera.cx - WIDTH / 2) <= 0.011 * WIDTH
    assert abs(camera.cy - HEIGHT / 2) <= 0.011 * HEIGHT
    assert camera.fx == pytest.approx(camera.fy)


def test_ground_truth_mesh_is_coloured_like_the_textures(gt_mesh):
    mesh, _ = gt_mesh
    assert mesh.has_vertex_colors() and len(mesh.triangles) > 3000
    colours = np.asarray(mesh.vertex_colors)
    assert colours.std(axis=0).min() > 0.05
    assert len(np.unique(np.round(colours * 255), axis=0)) > 200


def test_depth_lies_on_the_ground_truth_mesh(scene_root, gt_mesh):
    scene = load_scene(scene_root)
    _, raycasting = gt_mesh
    worst = []
    for name in scene.image_names[::9]:
        depth = scene.read_gt_depth(name)
        assert np.all(depth > 0), "a closed room leaves no pixel without a surface"
        points = scene.cameras[name].unproject_depth(depth.astype(np.float64)).reshape(-1, 3)
        query = o3d.core.Tensor(points.astype(np.float32))
        distance = raycasting.compute_distance(query).numpy()
        worst.append(distance.max())
    assert max(worst) < 1e-4


def test_normals_are_unit_face_the_camera_and_match_the_mesh(scene_root, gt_mesh):
    scene = load_scene(scene_root)
    _, raycasting = gt_mesh
    for name in ("0003.png", "0050.png", "0097.png"):
        camera = scene.cameras[name]
        normals = np.load(scene_root / "gt" / "normals" / f"{Path(name).stem}.npy").astype(
            np.float64
        )
        assert np.linalg.norm(normals, axis=2) == pytest.approx(np.ones((HEIGHT, WIDTH)), abs=2e-3)
        origin, directions = camera.pixel_rays()
        assert np.all(np.einsum("hwc,hwc->hw", normals, directions) < 0)
        rays = np.concatenate([np.broadcast_to(origin, directions.shape), directions], axis=-1)
        hits = raycasting.cast_rays(o3d.core.Tensor(rays.reshape(-1, 6).astype(np.float32)))
        mesh_normals = hits["primitive_normals"].numpy().reshape(HEIGHT, WIDTH, 3)
        agreement = np.abs(np.einsum("hwc,hwc->hw", normals, mesh_normals))
        assert np.mean(agreement > 0.99) > 0.98


def test_no_camera_is_inside_or_against_furniture(scene_root, gt_mesh):
    scene = load_scene(scene_root)
    _, raycasting = gt_mesh
    config = SynthConfig()
    centres = np.stack([scene.cameras[n].center for n in scene.image_names])
    clearance = raycasting.compute_distance(o3d.core.Tensor(centres.astype(np.float32))).numpy()
    assert clearance.min() >= config.min_clearance_m
    nearest = min(scene.read_gt_depth(n).min() for n in scene.image_names)
    assert nearest > config.min_clearance_m
    assert centres[:, 2].min() >= 1.2 - 1e-9 and centres[:, 2].max() <= 1.7 + 1e-9


def test_path_is_smooth(scene_root):
    scene = load_scene(scene_root)
    cameras = [scene.cameras[n] for n in scene.image_names]
    centres = np.stack([c.center for c in cameras])
    steps = np.linalg.norm(np.diff(centres, axis=0), axis=1)
    assert steps.max() < 0.2
    forward = np.stack([c.R[2] for c in cameras])
    turn = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", forward[1:], forward[:-1]), -1, 1)))
    assert turn.max() < 15.0


def test_files_on_disk_are_what_the_generator_renders(scene_root):
    config = SynthConfig(views=VIEWS, width=WIDTH, height=HEIGHT)
    again = generate_scene(RoomKind.LIVING, 1, config)
    scene = load_scene(scene_root)
    for index in (0, 61):
        name = f"{index:04d}.png"
        view = again.raycaster.render(again.cameras[index])
        assert np.array_equal(view.rgb, scene.read_image(name))
        assert np.array_equal(view.depth, scene.read_gt_depth(name))
        assert again.cameras[index].world_to_camera == pytest.approx(
            scene.cameras[name].world_to_camera, abs=1e-6
        )


def test_wide_split_takes_the_least_overlapping_views_of_the_largest_set(scene_root):
    from g4splat.synth.wide_split import overlap_matrix

    wide, default, largest = (read_split(scene_root / f) for f in ("split-wide.json", "split.json", "split-15.json"))
    assert len(wide.train) == 5 and set(wide.train) <= set(largest.train)
    assert wide.test == default.test
    scene = load_scene(scene_root)

    def worst(names):
        m = overlap_matrix([scene.read_gt_depth(n) for n in names], [scene.cameras[n] for n in names])
        return np.max(np.maximum(m, m.T)[np.triu_indices(len(names), 1)])

    assert worst(wide.train) <= worst(default.train)


def test_images_are_textured_not_flat(scene_root):
    scene = load_scene(scene_root)
    image = scene.read_image("0020.png").astype(np.float64)
    assert image.std() > 15.0
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 1000


_SMALL = SynthConfig(views=30, width=64, height=48)


def test_same_seed_same_scene_other_seed_other_scene():
    a = generate_scene(RoomKind.OFFICE, 5, _SMALL)
    b = generate_scene(RoomKind.OFFICE, 5, _SMALL)
    c = generate_scene(RoomKind.OFFICE, 6, _SMALL)
    assert np.array_equal(a.layout.mesh.vertices, b.layout.mesh.vertices)
    assert all(
        np.array_equal(x.world_to_camera, y.world_to_camera)
        for x, y in zip(a.cameras, b.cameras, strict=True)
    )
    assert np.array_equal(
        a.raycaster.render(a.cameras[4]).rgb, b.raycaster.render(b.cameras[4]).rgb
    )
    assert a.layout.mesh.vertices.shape != c.layout.mesh.vertices.shape or not np.allclose(
        a.layout.mesh.vertices, c.layout.mesh.vertices
    )
    assert not np.allclose(a.cameras[0].world_to_camera, c.cameras[0].world_to_camera)
    assert not np.array_equal(
        a.raycaster.render(a.cameras[4]).rgb, c.raycaster.render(c.cameras[4]).rgb
    )


def test_kinds_furnish_differently():
    scenes = {kind: generate_scene(kind, 2, _SMALL) for kind in RoomKind}
    contents = {kind: Counter(p.name for p in s.layout.pieces) for kind, s in scenes.items()}
    assert "sofa" in contents[RoomKind.LIVING]
    assert "desk" in contents[RoomKind.OFFICE]
    assert "bed" in contents[RoomKind.BEDROOM]
    assert len({frozenset(c.items()) for c in contents.values()}) == 3
    for scene in scenes.values():
        assert 8 <= len(scene.layout.pieces) <= 15
        room = scene.layout.room
        assert room.alcove_floor.area > 0.5, "an alcove makes the room more than one box"
        materials = {m.kind for m in scene.layout.materials}
        assert len(materials) >= 6


def test_train_views_spread_over_the_path_and_room():
    scene = generate_scene(RoomKind.BEDROOM, 3, SynthConfig(views=100, width=32, height=24))
    centres = np.stack([c.center for c in scene.cameras])
    train = centres[list(scene.splits.train[5])]
    assert np.linalg.norm(train[:, None] - train[None], axis=-1).max() > 1.0
    assert len(scene.splits.test) == 85
    assert np.diff(scene.splits.train[5]).min() == 20
