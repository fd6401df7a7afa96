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

from g4splat_inpainter.backends.checkpoint import compare_shapes, load_state_dict_file, module_shapes
from g4splat_inpainter.backends.tiny_tokenizer import write_tokenizer
from g4splat_inpainter.backends.viewcrafter.config import (
    CHECKPOINT,
    CONFIG_FILE,
    SPARSE_CHECKPOINT,
    TINY,
    ViewCrafterConfig,
    read_config,
)
from g4splat_inpainter.backends.viewcrafter.model import ViewCrafterModel, init_random
from g4splat_inpainter.backends.viewcrafter.tokenizer import TOKENIZER_DIR, TOKENIZER_FILES

SAFETENSORS = "model.safetensors"
DEEPSPEED_PREFIX = "_forward_module."


def checkpoint_file(folder: Path, config: ViewCrafterConfig) -> Path | None:
    """The weights file of `folder`: ``model.safetensors``, else the variant's ``.ckpt``."""
    for name in (SAFETENSORS, config.checkpoint_file, CHECKPOINT, SPARSE_CHECKPOINT):
        if (Path(folder) / name).is_file():
            return Path(folder) / name
    return None


def _unsafe(path: Path, exc: Exception) -> str | None:
    """The refusal message when `exc` is `weights_only` loading refusing an object, else None."""
    if "weights_only" not in str(exc) and "Unsupported global" not in str(exc):
        return None
    return (
        f"{path}: holds objects beyond tensors, which are not unpickled here; convert it once on a trusted "
        f"machine to {SAFETENSORS} (its state_dict; see the README's ViewCrafter weights)"
    )


def read_state_dict(path: Path, mmap: bool = True) -> dict[str, torch.Tensor]:
    """The tensors of ``model.safetensors`` or of a (Lightning) checkpoint's `state_dict`, the
    latter read with `weights_only` (memory-mapped with `mmap`: the tensors then read the file
    until they are copied, and a file overwritten in place under them is a crash).

    Raises:
        ValueError: the checkpoint holds more than tensors and plain containers.
    """
    path = Path(path)
    if path.suffix == ".safetensors":
        return load_state_dict_file(path)
    try:
        state = torch.load(path, map_location="cpu", mmap=mmap, weights_only=True)
    except Exception as exc:
        message = _unsafe(path, exc)
        if message is None:
            raise
        raise ValueError(message) from exc
    if isinstance(state, Mapping) and isinstance(state.get("state_dict"), Mapping):
        state = state["state_dict"]
    elif isinstance(state, Mapping) and isinstance(state.get("module"), Mapping):
        # A DeepSpeed checkpoint, which the reference's loader also accepts.
        state = {name.removeprefix(DEEPSPEED_PREFIX): value for name, value in state["module"].items()}
    return {name: value for name, value in state.items() if isinstance(value, torch.Tensor)}


def expected_shapes(config: ViewCrafterConfig) -> dict[str, tuple[int, ...]]:
    """Name -> shape of the model's state dict (built on the meta device)."""
    with torch.device("meta"):
        return module_shapes(ViewCrafterModel(config))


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
        found = {name: tuple(value.shape) for name, value in read_state_dict(path).items()}
    except ValueError as exc:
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
    write_tokenizer(folder / TOKENIZER_DIR)
    (folder / CONFIG_FILE).write_text(TINY.model_dump_json(indent=2) + "\n")
