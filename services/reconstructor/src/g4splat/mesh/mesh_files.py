"""`mesh.ply`, `mesh.glb`, `mesh.obj`: the vertex-coloured surface, in the scene world frame.

PLY and OBJ come from Open3D (PLY with uchar colours; OBJ with the common `v x y z r g b`
extension and `vn` normals, no material). GLB is written here: Open3D 0.19 embeds its buffer as
a base64 URI, declares a wrong index maximum and cannot read its own files back.
"""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path

import numpy as np
from g4splat_shared.atomic import atomic_write_bytes, atomic_write_with

from g4splat.mesh.types import TriangleMesh, to_open3d

_GLTF_FLOAT = 5126
_GLTF_UINT = 5125
_ARRAY_BUFFER = 34962
_ELEMENT_ARRAY_BUFFER = 34963
_TRIANGLES = 4


def _require_triangles(mesh: TriangleMesh) -> None:
    if mesh.is_empty():
        raise ValueError("refusing to export an empty mesh")


def write_mesh_ply(path: str | os.PathLike[str], mesh: TriangleMesh) -> Path:
    """Binary PLY with vertex positions, normals and uchar colours, written atomically."""
    return _write_with_open3d(path, mesh)


def write_mesh_obj(path: str | os.PathLike[str], mesh: TriangleMesh) -> Path:
    """Wavefront OBJ with per-vertex colours and normals, written atomically."""
    return _write_with_open3d(path, mesh)


def _write_with_open3d(path: str | os.PathLike[str], mesh: TriangleMesh) -> Path:
    import open3d as o3d

    _require_triangles(mesh)
    o3d_mesh = to_open3d(mesh)

    def write(tmp: str) -> None:
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            ok = o3d.io.write_triangle_mesh(tmp, o3d_mesh, write_ascii=False, compressed=False)
        if not ok:
            raise OSError(f"Open3D could not write {path}")

    return atomic_write_with(path, write)


def glb_bytes(mesh: TriangleMesh) -> bytes:
    """A glTF 2.0 binary of one triangle primitive with POSITION, NORMAL and COLOR_0.

    Float32 attributes, uint32 indices; positions carry their min/max as the spec requires.
    """
    _require_triangles(mesh)
    positions = mesh.vertices.astype(np.float32)
    lengths = np.linalg.norm(mesh.normals, axis=1, keepdims=True)
    normals = np.where(lengths > 1e-12, mesh.normals / np.maximum(lengths, 1e-12), [0.0, 0.0, 1.0])
    blocks = [
        positions,
        normals.astype(np.float32),
        np.clip(mesh.colors, 0.0, 1.0).astype(np.float32),
        mesh.triangles.astype(np.uint32).reshape(-1),
    ]
    views, offset = [], 0
    for i, block in enumerate(blocks):
        views.append(
            {
                "buffer": 0,
                "byteOffset": offset,
                "byteLength": block.nbytes,
                "target": _ELEMENT_ARRAY_BUFFER if i == 3 else _ARRAY_BUFFER,
            }
        )
        offset += block.nbytes
    count = mesh.num_vertices
    accessors = [
        {
            "bufferView": 0,
            "componentType": _GLTF_FLOAT,
            "count": count,
            "type": "VEC3",
            "min": positions.min(axis=0).tolist(),
            "max": positions.max(axis=0).tolist(),
        },
        {"bufferView": 1, "componentType": _GLTF_FLOAT, "count": count, "type": "VEC3"},
        {"bufferView": 2, "componentType": _GLTF_FLOAT, "count": count, "type": "VEC3"},
        {
            "bufferView": 3,
            "componentType": _GLTF_UINT,
            "count": 3 * mesh.num_triangles,
            "type": "SCALAR",
            "min": [int(mesh.triangles.min())],
            "max": [int(mesh.triangles.max())],
        },
    ]
    document = {
        "asset": {"version": "2.0", "generator": "g4splat"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [
            {
                "primitives": [
                    {
                        "attributes": {"POSITION": 0, "NORMAL": 1, "COLOR_0": 2},
                        "indices": 3,
                        "mode": _TRIANGLES,
                    }
                ]
            }
        ],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": offset}],
    }
    json_chunk = json.dumps(document, separators=(",", ":")).encode("utf-8")
    json_chunk += b" " * (-len(json_chunk) % 4)
    bin_chunk = b"".join(block.astype(block.dtype.newbyteorder("<")).tobytes() for block in blocks)
    bin_chunk += b"\0" * (-len(bin_chunk) % 4)
    total = 12 + 8 + len(json_chunk) + 8 + len(bin_chunk)
    return b"".join(
        [
            struct.pack("<4sII", b"glTF", 2, total),
            struct.pack("<I4s", len(json_chunk), b"JSON"),
            json_chunk,
            struct.pack("<I4s", len(bin_chunk), b"BIN\0"),
            bin_chunk,
        ]
    )


def write_mesh_glb(path: str | os.PathLike[str], mesh: TriangleMesh) -> Path:
    """glTF binary (see `glb_bytes`), written atomically."""
    return atomic_write_bytes(path, glb_bytes(mesh))


def write_mesh_files(out_dir: str | os.PathLike[str], mesh: TriangleMesh, stem: str = "mesh") -> list[Path]:
    """`<stem>.ply`, `<stem>.glb` and `<stem>.obj` in `out_dir`."""
    out = Path(out_dir)
    return [
        write_mesh_ply(out / f"{stem}.ply", mesh),
        write_mesh_glb(out / f"{stem}.glb", mesh),
        write_mesh_obj(out / f"{stem}.obj", mesh),
    ]
