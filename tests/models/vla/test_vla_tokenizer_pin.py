"""The tiny text tokenizer is pinned (docs/design.md §10): the shipped tiny_bpe_768.json gives, for fixed strings,
the token ids stored in tests/artifacts/tiny_tokenizer_ids.json. Those ids were written once by the tokenizer that
trained ``gala_vla.mini`` (the BPE trained on the built-in corpus by ``tokenizers`` 0.23.3) and are never
regenerated: a difference means the VLA would read other ids than it was trained on."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

pytest.importorskip("transformers", reason="stage 2 needs transformers (docs/design.md §10)")

from gala_exp.models.vla import tokenizer as tk
from gala_exp.models.vla.bridge import add_bridge_tokens, bridge_token_names

IDS = Path(__file__).resolve().parents[2] / "artifacts" / "tiny_tokenizer_ids.json"


def test_the_pinned_file_gives_the_stored_ids():
    stored = json.loads(IDS.read_text(encoding="utf-8"))
    tok = tk.tiny_tokenizer()
    assert len(tok) == stored["vocab_size"] == 510
    for text, ids in stored["strings"].items():
        assert tok(text, add_special_tokens=False)["input_ids"] == ids, text
        assert tok.decode(ids) == text  # byte-level: lossless
    add_bridge_tokens(tok, 8)
    prompt = tk.chat_prompts(tok, ["pick up the red cup"], [4], suffix="".join(bridge_token_names(8)))[0]
    assert prompt == stored["prompt"]["text"]
    assert tok(prompt, add_special_tokens=False)["input_ids"] == stored["prompt"]["ids"]


def test_the_file_is_the_one_pinned_and_a_changed_file_is_refused(tmp_path, monkeypatch):
    assert hashlib.sha256(tk.TINY_BPE_FILE.read_bytes()).hexdigest() == tk.TINY_BPE_SHA256
    edited = tmp_path / "tiny_bpe_768.json"
    data = json.loads(tk.TINY_BPE_FILE.read_text(encoding="utf-8"))
    data["model"]["merges"] = data["model"]["merges"][:-1]
    edited.write_text(json.dumps(data), encoding="utf-8")
    monkeypatch.setattr(tk, "TINY_BPE_FILE", edited)
    tk._pinned_tokenizer_json.cache_clear()
    try:
        with pytest.raises(ValueError, match="not the pinned"):
            tk.tiny_tokenizer()
    finally:
        monkeypatch.undo()
        tk._pinned_tokenizer_json.cache_clear()


def test_the_installed_tokenizers_still_trains_the_pinned_vocabulary():
    """Informative, not load-bearing: the corpus trained by the installed ``tokenizers`` gives the pinned file's
    vocabulary and merges. Should a release train differently this fails while the pinned ids above still hold;
    then the file stays and this test's expectation is what changes."""
    pinned = json.loads(tk.TINY_BPE_FILE.read_text(encoding="utf-8"))
    trained = json.loads(tk._trained_tokenizer_json(768))
    assert trained["model"]["vocab"] == pinned["model"]["vocab"]
    assert trained["model"]["merges"] == pinned["model"]["merges"]
