"""Prompts -> token ids as open_clip's `tokenize` gives them: start token, BPE tokens, end token,
zero padding to 77 (truncated with the end token kept).

The BPE tables are the CLIP ones (`vocab.json`, `merges.txt` in the weights folder's
``tokenizer/``, as in OpenCLIP's and Stable Diffusion 2's Hugging Face repositories), read by
transformers' `CLIPTokenizer`. The tiny models use the merge-free byte-level one of
`backends.tiny_tokenizer.write_tokenizer`, whose ids are valid for any vocabulary size.
"""

from __future__ import annotations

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
