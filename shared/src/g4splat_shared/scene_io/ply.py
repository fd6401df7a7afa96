"""Binary little-endian PLY files holding one `vertex` element of scalar properties.

The layout of Gaussian-splat PLY files (one row per splat, named float columns in a fixed order)
is exactly this, and so are point clouds with `red, green, blue` uchar colours.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from g4splat_shared.atomic import atomic_write_bytes

_PLY_TYPES: dict[np.dtype, str] = {
    np.dtype(np.float32): "float",
    np.dtype(np.float64): "double",
    np.dtype(np.uint8): "uchar",
    np.dtype(np.int32): "int",
    np.dtype(np.uint32): "uint",
}
_NUMPY_TYPES: dict[str, np.dtype] = {
    **{name: dtype for dtype, name in _PLY_TYPES.items()},
    "float32": np.dtype(np.float32),
    "float64": np.dtype(np.float64),
    "uint8": np.dtype(np.uint8),
    "int32": np.dtype(np.int32),
    "uint32": np.dtype(np.uint32),
}


def write_vertex_ply(path: str | os.PathLike[str], columns: Mapping[str, np.ndarray]) -> Path:
    """Write `columns` (name -> [N] array, in order) as the vertex element of a PLY, atomically.

    Each column keeps its dtype (float32, float64, uint8, int32 or uint32).

    Raises:
        ValueError: columns of different lengths, not 1-D, or of another dtype.
    """
    names = list(columns)
    arrays = [np.asarray(columns[name]) for name in names]
    if not arrays:
        raise ValueError("need at least one column")
    n = len(arrays[0])
    for name, array in zip(names, arrays):
        if array.ndim != 1 or len(array) != n:
            raise ValueError(f"column {name!r} must be [{n}], got {list(array.shape)}")
        if array.dtype not in _PLY_TYPES:
            raise ValueError(f"column {name!r} has unsupported dtype {array.dtype}")
    record = np.dtype([(name, array.dtype.newbyteorder("<")) for name, array in zip(names, arrays)])
    table = np.empty(n, dtype=record)
    for name, array in zip(names, arrays):
        table[name] = array
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {n}"]
    header += [f"property {_PLY_TYPES[a.dtype]} {name}" for name, a in zip(names, arrays)]
    header.append("end_header")
    return atomic_write_bytes(path, ("\n".join(header) + "\n").encode("ascii") + table.tobytes())


def read_vertex_ply(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """Columns of the vertex element of a binary little-endian PLY, in file order.

    Raises:
        ValueError: not a PLY, another encoding, list properties, or other elements first.
    """
    data = Path(path).read_bytes()
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\n") or end < 0:
        raise ValueError(f"{path} is not a PLY file")
    lines = data[:end].decode("ascii").splitlines()[1:]
    if "format binary_little_endian 1.0" not in lines:
        raise ValueError(f"{path}: only binary_little_endian PLY is read")
    fields: list[tuple[str, np.dtype]] = []
    count = None
    for line in lines:
        words = line.split()
        if words[0] == "element":
            if count is not None or words[1] != "vertex":
                raise ValueError(f"{path}: only a single vertex element is read")
            count = int(words[2])
        elif words[0] == "property":
            if words[1] == "list" or words[1] not in _NUMPY_TYPES:
                raise ValueError(f"{path}: unsupported property {line!r}")
            fields.append((words[2], _NUMPY_TYPES[words[1]].newbyteorder("<")))
    if count is None:
        raise ValueError(f"{path}: no vertex element")
    table = np.frombuffer(data, dtype=np.dtype(fields), count=count, offset=end + len(b"end_header\n"))
    return {name: table[name].astype(dtype.newbyteorder("=")) for name, dtype in fields}
