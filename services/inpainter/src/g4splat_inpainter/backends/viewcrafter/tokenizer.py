"""Prompts -> token ids as open_clip's `tokenize` gives them: start token, BPE tokens, end token,
zero padding to 77 (truncated with the end token kept).

The BPE tables are the CLIP ones (`vocab.json`, `merges.txt` in the weights folder's
``tokenizer/``, as in OpenCLIP's and Stable Diffusion 2's Hugging Face repositories), read by
transformers' `CLIPTokenizer`. A tokenizer with only the byte-level tokens (no merges) gives
valid ids for any vocabulary size; the tiny models use it.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

from g4splat_inpainter.backends.viewcrafter.config import TEXT_TOKENS

TOKENIZER_DIR = "tokenizer"
TOKENIZER_FILES = ("vocab.json", "merges.txt")
START, END = "<|startoftext|>", "<|endoftext|>"


class PromptTokenizer:
    """Callable: list of prompts -> [B, 77] int64 token ids."""

    def __init__(self, folder: Path) -> None:
        from transformers import CLIPTokenizer

        self._bpe = CLIPTokenizer.from_pretrained(str(folder), local_files_only=True, bos_token=START, eos_token=END)
        self.vocab_size = len(self._bpe.get_vocab())

    def __call__(self, prompts: list[str]) -> torch.Tensor:
        ids = torch.zeros(len(prompts), TEXT_TOKENS, dtype=torch.long)
        for row, prompt in enumerate(prompts):
            tokens = self._bpe(prompt)["input_ids"][:TEXT_TOKENS]
            tokens[-1] = self._bpe.eos_token_id
            ids[row, : len(tokens)] = torch.tensor(tokens)
        return ids


def byte_level_vocabulary() -> list[str]:
    """The 256 byte symbols of CLIP's BPE, each also as a word end, then the two special
    tokens: the first 512 entries of CLIP's vocabulary, in its order."""
    symbols = byte_symbols()
    return symbols + [s + "</w>" for s in symbols] + [START, END]


def byte_symbols() -> list[str]:
    """The characters byte-level BPE writes for the bytes, in CLIP's vocabulary order: the
    printable Latin-1 bytes as themselves, then the other 68 bytes as code points 256.. (GPT-2's
    table)."""
    printable = [*range(ord("!"), ord("~") + 1), *range(ord("¡"), ord("¬") + 1), *range(ord("®"), ord("ÿ") + 1)]
    return [chr(b) for b in printable] + [chr(256 + n) for n in range(256 - len(printable))]


def write_byte_level_tokenizer(folder: Path) -> Path:
    """Write a merge-free CLIP tokenizer (514 tokens) into `folder`; returns it."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    vocab = {token: index for index, token in enumerate(byte_level_vocabulary())}
    (folder / "vocab.json").write_text(json.dumps(vocab, ensure_ascii=False))
    (folder / "merges.txt").write_text("#version: 0.2\n")
    return folder
