"""A complete CLIP BPE tokenizer folder without a download, for tiny random models."""

from __future__ import annotations

import json
from pathlib import Path


def byte_level_vocab() -> list[str]:
    """CLIP's byte-to-unicode alphabet, each symbol alone and word-final, then the two specials:
    a complete (if merge-free) CLIP BPE vocabulary of 514 tokens for tiny models."""
    printable = [*range(ord("!"), ord("~") + 1), *range(ord("¡"), ord("¬") + 1), *range(ord("®"), ord("ÿ") + 1)]
    codes = printable[:]
    extra = 0
    for byte in range(256):
        if byte not in printable:
            printable.append(byte)
            codes.append(256 + extra)
            extra += 1
    symbols = [chr(c) for c in codes]
    return symbols + [s + "</w>" for s in symbols] + ["<|startoftext|>", "<|endoftext|>"]


def write_tokenizer(folder: Path) -> None:
    """A CLIP tokenizer folder (vocab.json, merges.txt, configs) with the byte-level vocabulary."""
    folder.mkdir(parents=True, exist_ok=True)
    vocab = byte_level_vocab()
    (folder / "vocab.json").write_text(json.dumps({token: i for i, token in enumerate(vocab)}))
    (folder / "merges.txt").write_text("#version: 0.2\n")
    config = {
        "tokenizer_class": "CLIPTokenizer", "model_max_length": 77, "bos_token": "<|startoftext|>",
        "eos_token": "<|endoftext|>", "unk_token": "<|endoftext|>", "pad_token": "<|endoftext|>",
    }  # fmt: skip
    (folder / "tokenizer_config.json").write_text(json.dumps(config, indent=2))
    special = {k: config[k] for k in ("bos_token", "eos_token", "unk_token", "pad_token")}
    (folder / "special_tokens_map.json").write_text(json.dumps(special, indent=2))
