from __future__ import annotations

import numpy as np
import pytest
from g4splat_shared.scene_io.ply import read_vertex_ply, write_vertex_ply

from g4splat.export.splats import (
    FLAT_SCALE_EPS,
    SplatSet,
    read_splats_ply,
    write_2dgs_ply,
    write_3dgs_ply,
)

HEAD = ["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"]
REST = [f"f_rest_{i}" for i in range(45)]
ROT = ["rot_0", "rot_1", "rot_2", "rot_3"]


def random_splats(n: int = 257, rest: int = 15, seed: int = 0) -> SplatSet:
    rng = np.random.default_rng(seed)
    quats = rng.normal(size=(n, 4))
    return SplatSet(
        means=rng.normal(size=(n, 3)),
        quats=quats / np.linalg.norm(quats, axis=1, keepdims=True),
        log_scales=rng.uniform(-6, -1, (n, 2)),
        opacity_logits=rng.normal(size=n),
        sh_dc=rng.normal(size=(n, 3)),
        sh_rest=rng.normal(size=(n, rest, 3)),
    )


def rotation_z_axis(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q.T
    return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=1)


def test_2dgs_layout_names_order_and_values(tmp_path):
    splats = random_splats()
    write_2dgs_ply(tmp_path / "splats.ply", splats)
    columns = read_vertex_ply(tmp_path / "splats.ply")
    assert list(columns) == HEAD + REST + ["opacity", "scale_0", "scale_1"] + ROT
    assert all(c.dtype == np.float32 and len(c) == splats.count for c in columns.values())
    np.testing.assert_array_equal(columns["y"], splats.means[:, 1])
    np.testing.assert_array_equal(columns["opacity"], splats.opacity_logits)
    np.testing.assert_array_equal(columns["scale_1"], splats.log_scales[:, 1])
    np.testing.assert_array_equal(columns["rot_0"], splats.quats[:, 0])
    np.testing.assert_array_equal(columns["f_dc_2"], splats.sh_dc[:, 2])
    # Channel-major higher-order SH: f_rest_{c * 15 + k} is channel c, coefficient k.
    np.testing.assert_array_equal(columns["f_rest_0"], splats.sh_rest[:, 0, 0])
    np.testing.assert_array_equal(columns["f_rest_14"], splats.sh_rest[:, 14, 0])
    np.testing.assert_array_equal(columns["f_rest_15"], splats.sh_rest[:, 0, 1])
    np.testing.assert_array_equal(columns["f_rest_44"], splats.sh_rest[:, 14, 2])
    normals = np.stack([columns["nx"], columns["ny"], columns["nz"]], axis=1)
    np.testing.assert_allclose(normals, rotation_z_axis(splats.quats.astype(np.float64)), atol=1e-5)

    back = read_splats_ply(tmp_path / "splats.ply")
    for name in ("means", "log_scales", "opacity_logits", "sh_dc", "sh_rest"):
        np.testing.assert_array_equal(getattr(back, name), getattr(splats, name), err_msg=name)
    np.testing.assert_allclose(back.quats, splats.quats, atol=1e-6)


def test_3dgs_layout_adds_a_flat_third_scale(tmp_path):
    splats = random_splats(rest=3)
    write_3dgs_ply(tmp_path / "splats_3dgs.ply", splats)
    columns = read_vertex_ply(tmp_path / "splats_3dgs.ply")
    assert list(columns) == HEAD + REST + ["opacity", "scale_0", "scale_1", "scale_2"] + ROT
    np.testing.assert_allclose(columns["scale_2"], np.log(FLAT_SCALE_EPS), rtol=1e-6)
    assert np.all(np.exp(columns["scale_2"]) < np.exp(np.minimum(columns["scale_0"], columns["scale_1"])) * 1e-3)
    # Degree-1 SH fills the first 3 coefficients of each channel; the rest are zero.
    np.testing.assert_array_equal(columns["f_rest_2"], splats.sh_rest[:, 2, 0])
    np.testing.assert_array_equal(columns["f_rest_3"], 0.0)
    np.testing.assert_array_equal(columns["f_rest_16"], splats.sh_rest[:, 1, 1])
    back = read_splats_ply(tmp_path / "splats_3dgs.ply")
    np.testing.assert_array_equal(back.sh_rest[:, :3], splats.sh_rest)
    np.testing.assert_array_equal(back.sh_rest[:, 3:], 0.0)
    np.testing.assert_array_equal(back.log_scales, splats.log_scales)


def test_header_is_standard_binary_ply(tmp_path):
    write_3dgs_ply(tmp_path / "s.ply", random_splats(n=5, rest=0))
    data = (tmp_path / "s.ply").read_bytes()
    header = data[: data.index(b"end_header\n")].decode().splitlines()
    assert header[:3] == ["ply", "format binary_little_endian 1.0", "element vertex 5"]
    assert header[3:] == [f"property float {n}" for n in HEAD + REST + ["opacity", "scale_0", "scale_1", "scale_2"] + ROT]
    assert len(data) - data.index(b"end_header\n") - len(b"end_header\n") == 5 * 62 * 4


def test_vertex_ply_keeps_mixed_dtypes_and_rejects_bad_columns(tmp_path):
    xyz = np.arange(12, dtype=np.float32).reshape(4, 3)
    rgb = np.array([[0, 128, 255]] * 4, dtype=np.uint8)
    write_vertex_ply(tmp_path / "p.ply", {"x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2], "red": rgb[:, 0], "green": rgb[:, 1], "blue": rgb[:, 2]})
    back = read_vertex_ply(tmp_path / "p.ply")
    assert list(back) == ["x", "y", "z", "red", "green", "blue"]
    assert back["green"].dtype == np.uint8 and back["green"][0] == 128
    np.testing.assert_array_equal(back["z"], xyz[:, 2])
    with pytest.raises(ValueError, match="must be"):
        write_vertex_ply(tmp_path / "bad.ply", {"x": np.zeros(3, np.float32), "y": np.zeros(2, np.float32)})
    with pytest.raises(ValueError, match="dtype"):
        write_vertex_ply(tmp_path / "bad.ply", {"x": np.zeros(3, np.int8)})
    with pytest.raises(ValueError, match="not a 2DGS or 3DGS"):
        read_splats_ply(tmp_path / "p.ply")


def test_shapes_are_checked():
    with pytest.raises(ValueError, match="log_scales"):
        SplatSet(np.zeros((2, 3)), np.ones((2, 4)), np.zeros((2, 3)), np.zeros(2), np.zeros((2, 3)), np.zeros((2, 0, 3)))
