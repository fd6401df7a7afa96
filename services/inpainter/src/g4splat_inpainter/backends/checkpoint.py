"""Checkpoint files of the diffusion backends: tensor names and shapes without loading them,
and the comparison of a file against the model it must load into strictly.

Shared by every backend's `weights.check_weights`, so each problem reads the same way: the file,
then the tensor, then what is wrong.
"""

from __future__ import annotations

import json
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


def compare_shapes(file: Path, found: Shapes, expected: Shapes, ignore_prefixes: tuple[str, ...] = ()) -> list[str]:
    """Every difference between the tensors of `file` and those the model expects.

    Args:
        file: named in each problem.
        found: the file's tensors.
        expected: the model's state dict shapes.
        ignore_prefixes: names in the file the model does not use by design (e.g. the text
            tower of a full CLIP checkpoint read as an image encoder).
    Returns:
        "FILE: missing tensor NAME (expected SHAPE)", "FILE: unexpected tensor NAME SHAPE" and
        "FILE: tensor NAME has shape A, expected B", at most `MAX_LISTED` of each kind, then a count.
    """
    missing = [f"{file}: missing tensor {k} (expected {list(expected[k])})" for k in sorted(expected) if k not in found]
    unexpected = [
        f"{file}: unexpected tensor {k} {list(found[k])}"
        for k in sorted(found)
        if k not in expected and not k.startswith(ignore_prefixes)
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


def check_module_file(
    folder: Path,
    stems: Iterable[str],
    expected: Shapes,
    problems: list[str],
    ignore_prefixes: tuple[str, ...] = (),
) -> None:
    """Append to `problems` what keeps `folder`'s weights file from loading strictly into a
    model with state dict shapes `expected`."""
    stems = list(stems)
    file = find_weights_file(folder, stems)
    if file is None:
        names = " or ".join(f"{s}.safetensors/.bin" for s in stems)
        problems.append(f"{folder}: missing weights file ({names})")
        return
    try:
        found = tensor_shapes(file)
    except Exception as exc:  # a truncated or foreign file: say which and why
        problems.append(f"{file}: unreadable ({type(exc).__name__}: {exc})")
        return
    problems.extend(compare_shapes(file, found, expected, ignore_prefixes))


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
