"""ViewCrafter's weights folder: validate it, read it, or write a tiny random one.

Layout of ``<weights_dir>/viewcrafter/``:

- ``model.ckpt``: the Lightning checkpoint as published (Hugging Face `Drexubery/ViewCrafter_25`,
  `_16`, `_25_512`; `Drexubery/ViewCrafter_25_sparse` names it ``model_sparse.ckpt``), read with
  `torch.load(weights_only=True)`: only tensors and plain containers are unpickled. A checkpoint
  holding other objects is refused; convert it once on a trusted machine to ``model.safetensors``
  (its `state_dict`), which is preferred when present.
- ``tokenizer/vocab.json`` and ``tokenizer/merges.txt``: the CLIP BPE tables (from
  `laion/CLIP-ViT-H-14-laion2B-s32B-b79K` or `stabilityai/stable-diffusion-2-1/tokenizer`).
- ``config.json`` (optional): ``{"variant": "viewcrafter_25_512"}`` or any field of
  `ViewCrafterConfig`; ViewCrafter_25 without it.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import torch

from g4splat_inpainter.backends.viewcrafter.config import (
    CHECKPOINT,
    CONFIG_FILE,
    SPARSE_CHECKPOINT,
    TINY,
    ViewCrafterConfig,
    read_config,
)
from g4splat_inpainter.backends.viewcrafter.model import ViewCrafterModel, init_random
from g4splat_inpainter.backends.viewcrafter.tokenizer import TOKENIZER_DIR, TOKENIZER_FILES, write_byte_level_tokenizer

SAFETENSORS = "model.safetensors"
# Most problems listed per kind before the rest are counted (a wrong variant gives thousands).
MAX_LISTED = 20

Shapes = dict[str, tuple[int, ...]]


class UnsafeCheckpoint(Exception):
    """The checkpoint holds objects that `weights_only` loading refuses."""


def checkpoint_file(folder: Path, config: ViewCrafterConfig) -> Path | None:
    """The weights file of `folder`: ``model.safetensors``, else the variant's ``.ckpt``."""
    for name in (SAFETENSORS, config.checkpoint_file, CHECKPOINT, SPARSE_CHECKPOINT):
        if (Path(folder) / name).is_file():
            return Path(folder) / name
    return None


def read_state_dict(path: Path, mmap: bool = True) -> dict[str, torch.Tensor]:
    """The tensors of a safetensors file or of a (Lightning) checkpoint's `state_dict`.

    Raises:
        UnsafeCheckpoint: the torch file holds more than tensors and plain containers.
    """
    path = Path(path)
    if path.suffix == ".safetensors":
        from safetensors.torch import load_file

        return load_file(str(path))
    try:
        state = torch.load(path, map_location="cpu", mmap=mmap, weights_only=True)
    except Exception as exc:
        if "weights_only" not in str(exc) and "Unsupported global" not in str(exc):
            raise
        raise UnsafeCheckpoint(
            f"{path}: holds objects beyond tensors, which are not unpickled here; convert it once on a "
            f"trusted machine to {SAFETENSORS} (docs: ViewCrafter weights)"
        ) from exc
    if isinstance(state, Mapping) and isinstance(state.get("state_dict"), Mapping):
        state = state["state_dict"]
    return {name: value for name, value in state.items() if isinstance(value, torch.Tensor)}


def expected_shapes(config: ViewCrafterConfig) -> Shapes:
    """Name -> shape of the model's state dict (built on the meta device)."""
    with torch.device("meta"):
        model = ViewCrafterModel(config)
    return {name: tuple(value.shape) for name, value in model.state_dict().items()}


def compare_shapes(file: Path, found: Shapes, expected: Shapes) -> list[str]:
    """Every difference between `found` (the file's tensors) and `expected`, naming the file."""
    groups = [
        [f"{file}: missing tensor {k} (expected {list(expected[k])})" for k in sorted(expected) if k not in found],
        [f"{file}: unexpected tensor {k} {list(found[k])}" for k in sorted(found) if k not in expected],
        [
            f"{file}: tensor {k} has shape {list(found[k])}, expected {list(expected[k])}"
            for k in sorted(expected)
            if k in found and tuple(found[k]) != tuple(expected[k])
        ],
    ]
    problems = []
    for group in groups:
        problems += group[:MAX_LISTED]
        if len(group) > MAX_LISTED:
            problems.append(f"{file}: ... and {len(group) - MAX_LISTED} more like the above")
    return problems


def check_weights(folder: Path) -> list[str]:
    """Every problem of `folder` as ViewCrafter weights, each naming the file and the tensor
    (empty: the model loads strictly)."""
    folder = Path(folder)
    try:
        config = read_config(folder)
    except ValueError as exc:
        return [f"{folder / CONFIG_FILE}: {exc}"]
    problems = [
        f"{folder / TOKENIZER_DIR / name}: missing file"
        for name in TOKENIZER_FILES
        if not (folder / TOKENIZER_DIR / name).is_file()
    ]
    path = checkpoint_file(folder, config)
    if path is None:
        return [f"{folder}: missing weights file ({config.checkpoint_file} or {SAFETENSORS})", *problems]
    try:
        found = {name: tuple(t.shape) for name, t in read_state_dict(path).items()}
    except UnsafeCheckpoint as exc:
        return [str(exc), *problems]
    except Exception as exc:  # a truncated or foreign file: say which and why
        return [f"{path}: unreadable ({type(exc).__name__}: {exc})", *problems]
    return compare_shapes(path, found, expected_shapes(config)) + problems


def write_tiny_weights(folder: Path, seed: int = 0) -> None:
    """A tiny random ViewCrafter in the published layout: ``model.ckpt`` (a Lightning-style
    checkpoint with the weights under `state_dict`), ``tokenizer/``, ``config.json``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    model = ViewCrafterModel(TINY)
    init_random(model, seed)
    checkpoint = {"state_dict": model.state_dict(), "epoch": 0, "global_step": 0}
    temporary = folder / f".{CHECKPOINT}.tmp"
    torch.save(checkpoint, temporary)
    temporary.replace(folder / CHECKPOINT)
    write_byte_level_tokenizer(folder / TOKENIZER_DIR)
    (folder / CONFIG_FILE).write_text(TINY.model_dump_json(indent=2) + "\n")
