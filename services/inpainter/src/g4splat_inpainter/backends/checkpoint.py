"""Checkpoint files of the diffusion backends: tensor names and shapes without loading them,
and the comparison of a file against the model it must load into strictly.

Shared by every backend's `weights.check_weights`, so each problem reads the same way: the file,
then the tensor, then what is wrong.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path

import torch

Shapes = dict[str, tuple[int, ...]]

# Most problems listed for one file before the rest are counted (a wrong config gives thousands).
MAX_LISTED = 20


def tensor_shapes(path: Path) -> Shapes:
    """Name -> shape of every tensor in a .safetensors (header only) or a torch .bin/.ckpt file
    (memory-mapped, `weights_only`)."""
    path = Path(path)
    if path.suffix == ".safetensors":
        from safetensors import safe_open

        with safe_open(str(path), framework="pt") as handle:
            return {name: tuple(handle.get_slice(name).get_shape()) for name in handle.keys()}
    state = torch.load(path, map_location="cpu", mmap=True, weights_only=True)
    if isinstance(state, Mapping) and "state_dict" in state and isinstance(state["state_dict"], Mapping):
        state = state["state_dict"]
    return {name: tuple(value.shape) for name, value in state.items() if isinstance(value, torch.Tensor)}


def module_shapes(module: torch.nn.Module) -> Shapes:
    """Name -> shape of a module's state dict (build it on the meta device: no memory used)."""
    return {name: tuple(value.shape) for name, value in module.state_dict().items()}


def find_weights_file(folder: Path, stems: Iterable[str]) -> Path | None:
    """The first of ``<stem>.safetensors``, ``<stem>.bin`` that exists in `folder`."""
    for stem in stems:
        for suffix in (".safetensors", ".bin"):
            candidate = Path(folder) / f"{stem}{suffix}"
            if candidate.is_file():
                return candidate
    return None


def compare_shapes(
    file: Path,
    found: Shapes,
    expected: Shapes,
    ignore_prefixes: tuple[str, ...] = (),
    ignore_suffixes: tuple[str, ...] = ("embeddings.position_ids",),
) -> list[str]:
    """Every difference between the tensors of `file` and those the model expects.

    Args:
        file: named in each problem.
        found: the file's tensors.
        expected: the model's state dict shapes.
        ignore_prefixes: names in the file the model does not use by design (e.g. the text
            tower of a full CLIP checkpoint read as an image encoder).
        ignore_suffixes: likewise, by their end (transformers drops older checkpoints'
            `position_ids` buffers on load).
    Returns:
        "FILE: missing tensor NAME (expected SHAPE)", "FILE: unexpected tensor NAME SHAPE" and
        "FILE: tensor NAME has shape A, expected B", at most `MAX_LISTED` of each kind, then a count.
    """
    missing = [f"{file}: missing tensor {k} (expected {list(expected[k])})" for k in sorted(expected) if k not in found]
    unexpected = [
        f"{file}: unexpected tensor {k} {list(found[k])}"
        for k in sorted(found)
        if k not in expected and not k.startswith(ignore_prefixes) and not k.endswith(ignore_suffixes)
    ]
    wrong = [
        f"{file}: tensor {k} has shape {list(found[k])}, expected {list(expected[k])}"
        for k in sorted(expected)
        if k in found and tuple(found[k]) != tuple(expected[k])
    ]
    problems = []
    for group in (missing, unexpected, wrong):
        problems.extend(group[:MAX_LISTED])
        if len(group) > MAX_LISTED:
            problems.append(f"{file}: ... and {len(group) - MAX_LISTED} more like the above")
    return problems


def read_json(path: Path, problems: list[str]) -> dict | None:
    """The JSON object at `path`, or None with the reason appended to `problems`."""
    if not path.is_file():
        problems.append(f"{path}: missing file")
        return None
    try:
        value = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        problems.append(f"{path}: not valid JSON ({exc})")
        return None
    if not isinstance(value, dict):
        problems.append(f"{path}: expected a JSON object")
        return None
    return value


def find_weight_files(folder: Path, stems: Iterable[str]) -> list[Path] | None:
    """The file, or the shards named by ``<stem>.<ext>.index.json``, of the first stem present."""
    for stem in stems:
        for suffix in (".safetensors", ".bin"):
            single = Path(folder) / f"{stem}{suffix}"
            if single.is_file():
                return [single]
            index = Path(folder) / f"{stem}{suffix}.index.json"
            if index.is_file():
                weight_map = json.loads(index.read_text()).get("weight_map", {})
                return [Path(folder) / name for name in sorted(set(weight_map.values()))]
    return None


def check_module_file(
    folder: Path,
    stems: Iterable[str],
    expected: Shapes,
    problems: list[str],
    ignore_prefixes: tuple[str, ...] = (),
) -> None:
    """Append to `problems` what keeps `folder`'s weights (one file or its shards) from loading
    strictly into a model with state dict shapes `expected`."""
    stems = list(stems)
    files = find_weight_files(folder, stems)
    if files is None:
        names = " or ".join(f"{s}.safetensors/.bin" for s in stems)
        problems.append(f"{folder}: missing weights file ({names})")
        return
    found: Shapes = {}
    for file in files:
        if not file.is_file():
            problems.append(f"{file}: missing shard")
            continue
        if not os.access(file, os.R_OK):
            problems.append(f"{file}: not readable by this process (uid {os.getuid()}, mode {file.stat().st_mode & 0o777:o})")
            return
        try:
            found.update(tensor_shapes(file))
        except Exception as exc:  # a truncated or foreign file: say which and why
            problems.append(f"{file}: unreadable ({type(exc).__name__}: {exc})")
            return
    label = files[0] if len(files) == 1 else Path(folder) / f"{files[0].name} (+{len(files) - 1} shards)"
    problems.extend(compare_shapes(label, found, expected, ignore_prefixes))


def load_state_dict_file(path: Path) -> dict[str, torch.Tensor]:
    """All tensors of a .safetensors or torch file, on the CPU."""
    path = Path(path)
    if path.suffix == ".safetensors":
        from safetensors.torch import load_file

        return load_file(str(path))
    state = torch.load(path, map_location="cpu", weights_only=True)
    if isinstance(state, Mapping) and "state_dict" in state:
        state = state["state_dict"]
    return dict(state)
