"""Text tokenizers for the stage-2 VLA; nothing is ever downloaded (docs/design.md §10).

- Tiny default (:func:`tiny_tokenizer`): a byte-level BPE of a fixed built-in corpus of manipulation instructions,
  with Qwen2.5-VL's special tokens and a chat template in Qwen's format. The default (768 entries asked, 510 made)
  is *pinned*: read from the shipped ``tiny_bpe_768.json`` (sha256 :data:`TINY_BPE_SHA256`, checked on load; the
  VLA cards record it), so a ``tokenizers`` release that trains differently cannot change what ``gala_vla.mini``
  reads. The file is what ``tokenizers`` 0.23 trains from :func:`_corpus`; other sizes are still trained here.
- Real runs (:func:`load_tokenizer` with a path): the tokenizer files of the local model directory
  (``tokenizer.json`` / ``tokenizer_config.json``), read with ``local_files_only``.

:func:`chat_prompts` writes the prompt of each sample (one image, then the instruction; generation prompt on)
with ``<|image_pad|>`` expanded to the image's merged-token count, and an optional suffix (the bridge tokens);
:func:`encode_prompts` tokenises them with left padding, so the suffix is the last positions of every row.
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import os
from collections.abc import Sequence
from pathlib import Path

from torch import Tensor

__all__ = ["IMAGE_PAD", "QWEN_SPECIAL_TOKENS", "TINY_BPE_FILE", "TINY_BPE_SHA256", "TINY_CHAT_TEMPLATE",
           "chat_prompts", "encode_prompts", "load_tokenizer", "special_token_ids", "tiny_tokenizer"]

IMAGE_PAD = "<|image_pad|>"
#: Qwen2.5-VL's control tokens the prompts use (the pad token first).
QWEN_SPECIAL_TOKENS = ("<|endoftext|>", "<|im_start|>", "<|im_end|>", "<|vision_start|>", "<|vision_end|>",
                       IMAGE_PAD, "<|video_pad|>")
SYSTEM_PROMPT = "You are a helpful assistant."

# Qwen2-VL's chat format: a default system turn, then each turn as <|im_start|>role\n ... <|im_end|>\n; an image
# part is <|vision_start|><|image_pad|><|vision_end|>; the generation prompt opens the assistant turn.
TINY_CHAT_TEMPLATE = (
    "{%- for message in messages -%}"
    "{%- if loop.first and message['role'] != 'system' -%}"
    "{{- '<|im_start|>system\\n" + SYSTEM_PROMPT + "<|im_end|>\\n' -}}"
    "{%- endif -%}"
    "{{- '<|im_start|>' + message['role'] + '\\n' -}}"
    "{%- if message['content'] is string -%}{{- message['content'] -}}"
    "{%- else -%}{%- for part in message['content'] -%}"
    "{%- if part['type'] == 'image' -%}{{- '<|vision_start|><|image_pad|><|vision_end|>' -}}"
    "{%- elif part['type'] == 'text' -%}{{- part['text'] -}}{%- endif -%}"
    "{%- endfor -%}{%- endif -%}"
    "{{- '<|im_end|>\\n' -}}"
    "{%- endfor -%}"
    "{%- if add_generation_prompt -%}{{- '<|im_start|>assistant\\n' -}}{%- endif -%}"
)

_VERBS = ("pick up", "place", "put", "move", "open", "close", "push", "pull", "grasp", "lift", "turn", "pour",
          "stack", "insert", "slide", "rotate", "press", "hand over", "wipe", "fold")
_OBJECTS = ("the red cup", "the blue bowl", "the apple", "the banana", "the bottle", "the can", "the drawer",
            "the microwave door", "the cabinet", "the lid", "the sponge", "the towel", "the mug", "the plate",
            "the box", "the block", "the milk", "the bread", "the knife", "the spoon", "the tomato", "the potato")
_PLACES = ("on the table", "into the basket", "in the sink", "onto the plate", "into the drawer", "on the shelf",
           "to the left", "to the right", "from the counter", "into the microwave", "next to the bowl",
           "with the left hand", "with the right hand", "with both hands")


def _corpus() -> list[str]:
    """The fixed training text of the tiny BPE: every verb x object x place instruction, plus the system prompt."""
    lines = [f"{v} {o} {p}." for v, o, p in itertools.product(_VERBS, _OBJECTS, _PLACES)]
    lines += [f"{v.capitalize()} {o}." for v, o in itertools.product(_VERBS, _OBJECTS)]
    return [SYSTEM_PROMPT, *lines, "0123456789 user assistant system"]


#: The pinned tiny BPE (the default vocab_size): the tokenizer.json ``gala_vla.mini`` was trained with.
TINY_BPE_FILE = Path(__file__).with_name("tiny_bpe_768.json")
TINY_BPE_SHA256 = "6f641a4fd2fe8de5659a43dbbb38412551b7539fc6ba3f07f156bdbc219e5842"
_PINNED_VOCAB_SIZE = 768


@functools.lru_cache(maxsize=1)
def _pinned_tokenizer_json() -> str:
    data = TINY_BPE_FILE.read_bytes()
    digest = hashlib.sha256(data).hexdigest()
    if digest != TINY_BPE_SHA256:
        raise ValueError(f"{TINY_BPE_FILE} has sha256 {digest}, not the pinned {TINY_BPE_SHA256}: the tiny "
                         "tokenizer's ids would differ from the ones the stage-2 models were trained on")
    return data.decode("utf-8")


def _tiny_tokenizer_json(vocab_size: int) -> str:
    return _pinned_tokenizer_json() if vocab_size == _PINNED_VOCAB_SIZE else _trained_tokenizer_json(vocab_size)


@functools.lru_cache(maxsize=4)
def _trained_tokenizer_json(vocab_size: int) -> str:
    from tokenizers import Tokenizer, decoders, models, pre_tokenizers, trainers

    tok = Tokenizer(models.BPE())
    tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    tok.decoder = decoders.ByteLevel()
    trainer = trainers.BpeTrainer(vocab_size=vocab_size, special_tokens=list(QWEN_SPECIAL_TOKENS),
                                  initial_alphabet=pre_tokenizers.ByteLevel.alphabet(), show_progress=False)
    tok.train_from_iterator(_corpus(), trainer=trainer)
    return tok.to_str()


def tiny_tokenizer(vocab_size: int = 768):
    """A fresh ``PreTrainedTokenizerFast``: byte-level BPE of up to ``vocab_size`` entries (256 bytes + merges + the 7
    special tokens; 768, the default, is the pinned file), pad ``<|endoftext|>``, left padding, Qwen-format chat template. Each call returns a new
    object (adding bridge tokens to one does not change another)."""
    from tokenizers import AddedToken, Tokenizer
    from transformers import PreTrainedTokenizerFast

    if vocab_size < 256 + len(QWEN_SPECIAL_TOKENS):
        raise ValueError(f"vocab_size must cover the 256 bytes and {len(QWEN_SPECIAL_TOKENS)} special tokens, "
                         f"got {vocab_size}")
    base = Tokenizer.from_str(_tiny_tokenizer_json(vocab_size))
    base.add_special_tokens([AddedToken(t, special=True, normalized=False) for t in QWEN_SPECIAL_TOKENS])
    tok = PreTrainedTokenizerFast(tokenizer_object=base,
                                  pad_token="<|endoftext|>", eos_token="<|im_end|>", padding_side="left",
                                  chat_template=TINY_CHAT_TEMPLATE)
    return tok


def load_tokenizer(path: str | os.PathLike | None = None, pretrained: bool = True, vocab_size: int = 768):
    """The tokenizer of the local model directory ``path`` (else ``$GALA_BACKBONE_PATH``; left padding; its own
    chat template) when ``pretrained``, else the tiny BPE. A missing directory, or one without tokenizer files or
    chat template, is a clear error."""
    if not pretrained:
        return tiny_tokenizer(vocab_size)
    from transformers import AutoTokenizer

    from gala_exp.models.vla.backbone import BACKBONE_PATH_ENV, resolve_model_dir

    root = resolve_model_dir(path)
    if root is None or not root.is_dir():
        raise FileNotFoundError(f"no tokenizer directory: set model.backbone.path or ${BACKBONE_PATH_ENV} to a local "
                                f"model directory (got {root}). Nothing is downloaded.")
    if not (root / "tokenizer.json").is_file() and not (root / "vocab.json").is_file():
        raise FileNotFoundError(f"{root} holds no tokenizer (tokenizer.json or vocab.json + merges.txt); stage 2 "
                                "reads the tokenizer of the local model directory. Nothing is downloaded.")
    tok = AutoTokenizer.from_pretrained(str(root), local_files_only=True)
    tok.padding_side = "left"
    if not tok.chat_template:
        raise ValueError(f"the tokenizer in {root} has no chat template (chat_template.json or tokenizer_config.json)")
    missing = [t for t in QWEN_SPECIAL_TOKENS[1:] if t not in tok.get_vocab()]
    if missing:
        raise ValueError(f"the tokenizer in {root} lacks Qwen2.5-VL's special tokens {missing}")
    if tok.pad_token is None:
        tok.pad_token = "<|endoftext|>"
    return tok


def special_token_ids(tokenizer) -> dict[str, int]:
    """The ids a Qwen2.5-VL config names: image / video pad, vision start / end, pad and end of turn (eos)."""
    ids = {name: tokenizer.convert_tokens_to_ids(tok) for name, tok in (
        ("image_token_id", IMAGE_PAD), ("video_token_id", "<|video_pad|>"),
        ("vision_start_token_id", "<|vision_start|>"), ("vision_end_token_id", "<|vision_end|>"))}
    ids["pad_token_id"] = tokenizer.pad_token_id
    ids["eos_token_id"] = tokenizer.convert_tokens_to_ids("<|im_end|>")
    return ids


def chat_prompts(tokenizer, language: Sequence[str], num_image_tokens: Sequence[int], suffix: str = "") -> list[str]:
    """One prompt per sample: a user turn with one image and the instruction, the generation prompt, ``suffix``.
    The image's single ``<|image_pad|>`` is expanded to ``num_image_tokens[i]`` copies (its merged tokens)."""
    if len(language) != len(num_image_tokens):
        raise ValueError(f"{len(language)} instructions but {len(num_image_tokens)} images")
    out = []
    for text, n in zip(language, num_image_tokens):
        if not isinstance(text, str):
            raise TypeError(f"language entries must be str, got {type(text).__name__}")
        if IMAGE_PAD in text:
            raise ValueError(f"an instruction may not contain {IMAGE_PAD}: {text!r}")
        messages = [{"role": "user", "content": [{"type": "image"}, {"type": "text", "text": text}]}]
        prompt = tokenizer.apply_chat_template(messages, tokenize=False, add_generation_prompt=True)
        if prompt.count(IMAGE_PAD) != 1:
            raise ValueError(f"the chat template wrote {prompt.count(IMAGE_PAD)} {IMAGE_PAD} for one image")
        out.append(prompt.replace(IMAGE_PAD, IMAGE_PAD * int(n)) + suffix)
    return out


def encode_prompts(tokenizer, prompts: Sequence[str]) -> tuple[Tensor, Tensor]:
    """-> input_ids (B, L) int64, attention_mask (B, L) int64, left-padded with the pad token."""
    enc = tokenizer(list(prompts), padding=True, padding_side="left", add_special_tokens=False,
                    return_tensors="pt")
    return enc["input_ids"].long(), enc["attention_mask"].long()

