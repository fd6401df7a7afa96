from __future__ import annotations

import json
import struct

import numpy as np
import open3d as o3d
import pytest

from g4splat.mesh.mesh_files import glb_bytes, write_mesh_files
from g4splat.mesh.types import TriangleMesh


def random_mesh(seed: int = 0) -> TriangleMesh:
    rng = np.random.default_rng(seed)
    base = o3d.geometry.TriangleMesh.create_sphere(radius=0.7, resolution=8)
    vertices = np.asarray(base.vertices) + rng.normal(0, 0.01, (len(base.vertices), 3)) + [1.0, -2.0, 0.5]
    normals = vertices - vertices.mean(0)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return TriangleMesh(vertices, np.asarray(base.triangles), rng.uniform(0, 1, vertices.shape), normals)


def parse_glb(data: bytes) -> tuple[dict, dict[str, np.ndarray]]:
    magic, version, total = struct.unpack_from("<4sII", data, 0)
    assert (magic, version, total) == (b"glTF", 2, len(data))
    json_len, json_type = struct.unpack_from("<I4s", data, 12)
    assert json_type == b"JSON" and json_len % 4 == 0
    doc = json.loads(data[20 : 20 + json_len])
    bin_len, bin_type = struct.unpack_from("<I4s", data, 20 + json_len)
    assert bin_type == b"BIN\0" and bin_len % 4 == 0
    blob = data[28 + json_len : 28 + json_len + bin_len]
    assert doc["buffers"][0]["byteLength"] <= bin_len
    dtypes = {5126: np.float32, 5125: np.uint32}
    widths = {"VEC3": 3, "SCALAR": 1}
    prim = doc["meshes"][0]["primitives"][0]
    arrays = {}
    for key, index in [*prim["attributes"].items(), ("indices", prim["indices"])]:
        acc = doc["accessors"][index]
        view = doc["bufferViews"][acc["bufferView"]]
        dtype = dtypes[acc["componentType"]]
        n = acc["count"] * widths[acc["type"]]
        arrays[key] = np.frombuffer(blob, dtype=dtype, count=n, offset=view["byteOffset"]).reshape(acc["count"], -1)
        assert view["byteLength"] == n * np.dtype(dtype).itemsize
    return doc, arrays


def test_ply_obj_glb_reload_with_positions_colours_and_faces(tmp_path):
    mesh = random_mesh()
    paths = write_mesh_files(tmp_path, mesh)
    assert [p.name for p in paths] == ["mesh.ply", "mesh.glb", "mesh.obj"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mesh.glb", "mesh.obj", "mesh.ply"], "no temp files left"

    ply = o3d.io.read_triangle_mesh(str(tmp_path / "mesh.ply"))
    np.testing.assert_allclose(np.asarray(ply.vertices), mesh.vertices, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(ply.triangles), mesh.triangles)
    np.testing.assert_allclose(np.asarray(ply.vertex_colors), mesh.colors, atol=0.5 / 255 + 1e-9)

    # Open3D's OBJ reader re-orders vertices: compare each triangle's corners by position.
    obj = o3d.io.read_triangle_mesh(str(tmp_path / "mesh.obj"))
    assert len(obj.triangles) == mesh.num_triangles
    obj_corners = np.asarray(obj.vertices)[np.asarray(obj.triangles)]
    np.testing.assert_allclose(obj_corners, mesh.vertices[mesh.triangles], atol=1e-5)
    obj_colors = np.asarray(obj.vertex_colors)[np.asarray(obj.triangles)]
    np.testing.assert_allclose(obj_colors, mesh.colors[mesh.triangles], atol=1e-5)

    doc, arrays = parse_glb((tmp_path / "mesh.glb").read_bytes())
    np.testing.assert_allclose(arrays["POSITION"], mesh.vertices, atol=1e-6)
    np.testing.assert_allclose(arrays["COLOR_0"], mesh.colors, atol=1e-6)
    np.testing.assert_allclose(arrays["NORMAL"], mesh.normals, atol=1e-6)
    np.testing.assert_array_equal(arrays["indices"].reshape(-1, 3), mesh.triangles)
    position = doc["accessors"][doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"]]
    np.testing.assert_allclose(position["min"], mesh.vertices.min(0), atol=1e-6)
    np.testing.assert_allclose(position["max"], mesh.vertices.max(0), atol=1e-6)


def test_glb_is_readable_by_an_independent_loader(tmp_path):
    mesh = random_mesh(seed=3)
    (tmp_path / "m.glb").write_bytes(glb_bytes(mesh))
    loaded = o3d.io.read_triangle_mesh(str(tmp_path / "m.glb"))
    assert len(loaded.triangles) == mesh.num_triangles
    corners = np.asarray(loaded.vertices)[np.asarray(loaded.triangles)]
    np.testing.assert_allclose(np.sort(corners.reshape(-1, 3), axis=0), np.sort(mesh.vertices[mesh.triangles].reshape(-1, 3), axis=0), atol=1e-5)


def test_empty_mesh_is_refused(tmp_path):
    empty = TriangleMesh(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)))
    with pytest.raises(ValueError, match="empty mesh"):
        write_mesh_files(tmp_path, empty)
