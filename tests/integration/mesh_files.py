"""Reading mesh.ply and mesh.glb with nothing but the standard library and numpy."""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass


@dataclass(frozen=True)
class MeshCounts:
    vertices: int
    faces: int


def ply_counts(data: bytes) -> MeshCounts:
    """Element counts from a PLY header (ascii or binary); checks the body is long enough."""
    end = data.find(b"end_header\n")
    assert data.startswith(b"ply\n") and end > 0, "not a PLY file"
    header = data[:end].decode("ascii").splitlines()
    fmt = next(line.split()[1] for line in header if line.startswith("format "))
    counts = {}
    for line in header:
        if line.startswith("element "):
            _, name, count = line.split()
            counts[name] = int(count)
    body = len(data) - end - len(b"end_header\n")
    if fmt.startswith("binary"):
        # Every vertex has at least three float32 coordinates.
        assert body >= counts.get("vertex", 0) * 12, "PLY body shorter than its vertices"
    return MeshCounts(vertices=counts.get("vertex", 0), faces=counts.get("face", 0))


def glb_counts(data: bytes) -> MeshCounts:
    """Vertex and triangle counts of a binary glTF 2.0 file, from its JSON chunk and accessors."""
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    assert magic == b"glTF" and version == 2 and length == len(data), "not a glTF 2.0 binary"
    chunk_length, chunk_type = struct.unpack_from("<I4s", data, 12)
    assert chunk_type == b"JSON"
    doc = json.loads(data[20 : 20 + chunk_length])
    vertices = faces = 0
    for mesh in doc["meshes"]:
        for primitive in mesh["primitives"]:
            vertices += doc["accessors"][primitive["attributes"]["POSITION"]]["count"]
            if "indices" in primitive:
                faces += doc["accessors"][primitive["indices"]]["count"] // 3
    binary_at = 20 + chunk_length
    if binary_at < len(data):
        bin_length, bin_type = struct.unpack_from("<I4s", data, binary_at)
        assert bin_type == b"BIN\x00" and binary_at + 8 + bin_length <= len(data)
        for view in doc.get("bufferViews", []):
            assert view.get("byteOffset", 0) + view["byteLength"] <= bin_length
    return MeshCounts(vertices=vertices, faces=faces)
