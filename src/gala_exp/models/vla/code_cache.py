"""The frozen stage-1 tokenizer's codes per training pair, cached by the tokenizer's digest (App. E-b: the bridge
targets are a fixed function of the (t, t + k) pair, so a run computes each pair's codes once).

::

    <cache dir>/<digest[:16]>.pt     {"digest", "num_tokens", "keys": (M, 3) int64 (dataset, episode, frame),
                                      "codes": (M, N) int64}

A pair's codes are the first ones computed for it: the robot clouds' per-frame resampling then draws once per pair,
as an offline precompute would. Another tokenizer (or a republished one) has another digest, so another file: a
cache never serves codes of a different tokenizer. Files are written atomically (temporary file + rename).
"""

from __future__ import annotations

import hashlib
import logging
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

log = logging.getLogger(__name__)

__all__ = ["CodeCache", "tokenizer_digest"]

PAIR_KEYS = ("dataset", "episode", "frame")


def tokenizer_digest(models: Sequence[nn.Module]) -> str:
    """sha256 over the state dicts (names, dtypes, shapes, bytes, in order) of the tokenizer's models."""
    h = hashlib.sha256()
    for i, m in enumerate(models):
        for name, t in m.state_dict().items():
            t = t.detach().cpu().contiguous()
            h.update(f"{i}/{name}/{t.dtype}/{tuple(t.shape)}".encode())
            h.update(t.view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


class CodeCache:
    """Codes per pair for one tokenizer (``digest``), ``num_tokens`` per pair; ``path``: a directory to persist
    to (None: this process only). ``cache(stage1_batch, compute)`` -> (B, N) int64."""

    def __init__(self, digest: str, num_tokens: int, directory: str | os.PathLike | None = None) -> None:
        self.digest, self.num_tokens = str(digest), int(num_tokens)
        self.path = None if directory is None else Path(directory) / f"{self.digest[:16]}.pt"
        self.table: dict[tuple[int, int, int], Tensor] = {}
        self.hits = self.misses = 0
        self._dirty = False
        if self.path is not None and self.path.is_file():
            saved = torch.load(self.path, map_location="cpu", weights_only=True)
            if saved.get("digest") != self.digest or int(saved.get("num_tokens", -1)) != self.num_tokens:
                raise ValueError(f"code cache {self.path} belongs to tokenizer {str(saved.get('digest'))[:16]} with "
                                 f"{saved.get('num_tokens')} tokens, not {self.digest[:16]} with {self.num_tokens}")
            for k, c in zip(saved["keys"].tolist(), saved["codes"]):
                self.table[tuple(k)] = c
            log.info("code cache %s: %d pairs", self.path, len(self.table))

    def __len__(self) -> int:
        return len(self.table)

    @staticmethod
    def _keys(batch: Mapping[str, Any]) -> list[tuple[int, int, int]]:
        missing = [k for k in PAIR_KEYS if k not in batch]
        if missing:
            raise KeyError(f"code cache: the batch has no {missing} (the pair's identity)")
        return [tuple(int(x) for x in row) for row in torch.stack([batch[k].long().cpu() for k in PAIR_KEYS], 1)]

    def lookup(self, batch: Mapping[str, Any]) -> Tensor | None:
        """(B, N) int64 codes of the batch's pairs (any batch with ``dataset``, ``episode``, ``frame``: the
        datamodule's, before any stage-1 view is built) when every pair is cached, else None."""
        keys = self._keys(batch)
        if not all(k in self.table for k in keys):
            return None
        self.hits += len(keys)
        return torch.stack([self.table[k] for k in keys]).to(batch[PAIR_KEYS[0]].device)

    def __call__(self, batch: Mapping[str, Any], compute: Callable[[Mapping[str, Any]], Tensor]) -> Tensor:
        cached = self.lookup(batch)
        if cached is not None:
            return cached
        keys = self._keys(batch)
        device = batch[PAIR_KEYS[0]].device
        codes = compute(batch)
        if codes.shape != (len(keys), self.num_tokens):
            raise ValueError(f"code cache: the tokenizer gave {tuple(codes.shape)}, expected ({len(keys)}, "
                             f"{self.num_tokens})")
        cpu = codes.detach().long().cpu()
        for k, c in zip(keys, cpu):
            if k in self.table:  # the first codes computed for a pair stay its codes
                self.hits += 1
            else:
                self.table[k] = c.clone()
                self.misses += 1
                self._dirty = True
        return torch.stack([self.table[k] for k in keys]).to(device)

    def save(self) -> Path | None:
        """Write the table (atomically) when it has new pairs and a directory; -> the file or None."""
        if self.path is None or not self._dirty:
            return None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        keys = sorted(self.table)
        tmp = self.path.with_name(f".{self.path.name}.tmp-{os.getpid()}")
        torch.save({"digest": self.digest, "num_tokens": self.num_tokens,
                    "keys": torch.tensor(keys, dtype=torch.long).reshape(-1, 3),
                    "codes": torch.stack([self.table[k] for k in keys]) if keys else
                    torch.zeros(0, self.num_tokens, dtype=torch.long)}, tmp)
        os.replace(tmp, self.path)
        self._dirty = False
        return self.path
