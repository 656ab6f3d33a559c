"""The stage-2 backbone and text tokenizer (docs/design.md §10): the tiny local BPE, prompts and image tokens as the
Qwen2.5-VL model expects them, the backbone's forward against transformers' own, local weights only."""

from __future__ import annotations

import json

import pytest
import torch

pytest.importorskip("transformers", reason="stage 2 needs transformers (docs/design.md §10)")

from transformers import Qwen2_5_VLModel

from gala_exp.models.vla.backbone import (
    BACKBONE_PATH_ENV,
    QWEN2_5_VL_3B_TEXT,
    QWEN2_5_VL_3B_VISION,
    QwenVLBackbone,
    check_model_dir,
    qwen_vl_config,
)
from gala_exp.models.vla.tokenizer import (
    IMAGE_PAD,
    QWEN_SPECIAL_TOKENS,
    chat_prompts,
    encode_prompts,
    load_tokenizer,
    special_token_ids,
    tiny_tokenizer,
)

TEXT = {
    "vocab_size": 1024, "hidden_size": 64, "intermediate_size": 128, "num_hidden_layers": 2, "num_attention_heads": 4,
    "num_key_value_heads": 2, "max_position_embeddings": 4096, "rms_norm_eps": 1e-6,
    "rope_parameters": {"rope_type": "default", "rope_theta": 1e6, "mrope_section": [2, 3, 3]},
}
VISION = {
    "depth": 2, "hidden_size": 32, "intermediate_size": 64, "num_heads": 2, "patch_size": 14, "temporal_patch_size": 2,
    "spatial_merge_size": 2, "out_hidden_size": 64, "fullatt_block_indexes": [1], "window_size": 112,
    "tokens_per_second": 2,
}


@pytest.fixture(scope="module")
def tok():
    return tiny_tokenizer()


@pytest.fixture(scope="module")
def backbone(tok):
    torch.manual_seed(0)
    return QwenVLBackbone(TEXT, VISION, token_ids=special_token_ids(tok)).eval()


def test_tiny_tokenizer_is_deterministic_and_has_qwens_special_tokens(tok):
    from gala_exp.models.vla import tokenizer as tmod

    tmod._pinned_tokenizer_json.cache_clear()  # read the shipped file again
    again = tiny_tokenizer()
    assert again.backend_tokenizer.to_str() == tok.backend_tokenizer.to_str()
    for t in QWEN_SPECIAL_TOKENS:
        assert tok.convert_ids_to_tokens(tok.convert_tokens_to_ids(t)) == t
        assert tok(t, add_special_tokens=False)["input_ids"] == [tok.convert_tokens_to_ids(t)]  # never split
    assert tok.pad_token == "<|endoftext|>" and tok.padding_side == "left"
    text = "Pick up the red cup, then put it in the sink!"
    assert tok.decode(tok(text, add_special_tokens=False)["input_ids"]) == text  # byte-level: lossless


def test_chat_prompt_is_qwens_format_with_the_image_pad_expanded(tok):
    [p] = chat_prompts(tok, ["open the drawer"], [3], suffix="<|im_end|>")
    assert p == ("<|im_start|>system\nYou are a helpful assistant.<|im_end|>\n<|im_start|>user\n<|vision_start|>"
                 + IMAGE_PAD * 3 + "<|vision_end|>open the drawer<|im_end|>\n<|im_start|>assistant\n<|im_end|>")
    with pytest.raises(ValueError, match="may not contain"):
        chat_prompts(tok, [f"look {IMAGE_PAD}"], [1])
    with pytest.raises(ValueError, match="2 instructions but 1 images"):
        chat_prompts(tok, ["a", "b"], [1])


def test_a_224_image_is_a_16x16_grid_of_64_merged_tokens_the_model_accepts(tok, backbone):
    images = torch.randint(0, 256, (2, 224, 224, 3), dtype=torch.uint8)
    pv, grid = backbone.process_images(images)
    assert grid.tolist() == [[1, 16, 16], [1, 16, 16]]
    assert pv.shape == (2 * 256, 3 * 2 * 14 * 14)
    assert backbone.num_image_tokens(grid) == [64, 64]
    ids, mask = encode_prompts(tok, chat_prompts(tok, ["pick up the cup", "x"], [64, 64]))
    assert ((ids == tok.convert_tokens_to_ids(IMAGE_PAD)).sum(1)).tolist() == [64, 64]
    # transformers' own forward (its vision tower, placeholder check and M-RoPE) is the reference
    with torch.no_grad():
        out = backbone(ids, mask, pv, grid)
        ref = backbone.eagle_model(input_ids=ids, attention_mask=mask, pixel_values=pv, image_grid_thw=grid,
                                   mm_token_type_ids=(ids == backbone.image_token_id).int(), use_cache=False)
    m = mask.bool()
    torch.testing.assert_close(out.hidden[m], ref.last_hidden_state[m], rtol=1e-5, atol=1e-5)
    assert bool((out.hidden[~m] == 0).all())
    merged = torch.cat(ref.image_outputs.pooler_output)
    torch.testing.assert_close(out.image_embeds.flatten(0, 1), merged, rtol=1e-5, atol=1e-5)
    short = ids.clone()
    short[0, int((ids[0] == backbone.image_token_id).nonzero()[0])] = 100  # one image token short
    with pytest.raises(ValueError, match="as many"):
        backbone(short, mask, pv, grid)


def test_left_padding_does_not_change_a_rows_features(tok, backbone):
    images = torch.randint(0, 256, (2, 224, 224, 3), dtype=torch.uint8)
    pv, grid = backbone.process_images(images)
    prompts = chat_prompts(tok, ["x", "open the drawer with the left hand and put the apple in it"], [64, 64])
    ids, mask = encode_prompts(tok, prompts)
    assert int(mask[0].sum()) < int(mask[1].sum()) and mask[0, 0] == 0  # row 0 is left-padded
    with torch.no_grad():
        both = backbone(ids, mask, pv, grid)
        ids0, mask0 = encode_prompts(tok, prompts[:1])
        alone = backbone(ids0, mask0, pv[:256], grid[:1])
    torch.testing.assert_close(both.hidden[0][mask[0].bool()], alone.hidden[0], rtol=1e-4, atol=1e-4)


def test_image_tower_is_frozen_but_the_merger_trains(backbone):
    trainable = {n.split(".")[2] for n, p in backbone.named_parameters() if p.requires_grad and ".visual." in n}
    assert trainable == {"merger"}
    assert all(p.requires_grad for p in backbone.eagle_model.language_model.parameters())
    b = QwenVLBackbone(TEXT, VISION, tune_projector=False)
    assert not any(p.requires_grad for p in b.eagle_model.visual.parameters())


def test_the_3b_layout_on_the_meta_device_has_qwen2_5_vl_3bs_parameter_count():
    with torch.device("meta"):
        model = Qwen2_5_VLModel(qwen_vl_config(QWEN2_5_VL_3B_TEXT, QWEN2_5_VL_3B_VISION))
    assert sum(p.numel() for p in model.visual.parameters()) == 668_684_288
    assert sum(p.numel() for p in model.language_model.parameters()) == 3_085_938_688
    assert sum(p.numel() for p in model.parameters()) == 3_754_622_976
    assert model.config.image_token_id == 151655


def test_pretrained_needs_a_complete_local_directory(tmp_path, monkeypatch):
    monkeypatch.delenv(BACKBONE_PATH_ENV, raising=False)
    with pytest.raises(FileNotFoundError,
                       match=f"model.backbone.path or \\${BACKBONE_PATH_ENV}.*Nothing is downloaded"):
        QwenVLBackbone(pretrained=True)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        check_model_dir(tmp_path / "absent")
    (tmp_path / "config.json").write_text("{}")
    (tmp_path / "model.safetensors.index.json").write_text(json.dumps(
        {"weight_map": {"a": "model-00001-of-00002.safetensors", "b": "model-00002-of-00002.safetensors"}}))
    (tmp_path / "model-00001-of-00002.safetensors").write_bytes(b"")
    with pytest.raises(FileNotFoundError, match="missing: model-00002-of-00002.safetensors, tokenizer.json"):
        check_model_dir(tmp_path)
    monkeypatch.setenv(BACKBONE_PATH_ENV, str(tmp_path))  # the environment variable names the directory too
    with pytest.raises(FileNotFoundError, match="missing: model-00002"):
        QwenVLBackbone(pretrained=True)
    with pytest.raises(FileNotFoundError, match="no tokenizer"):
        load_tokenizer(tmp_path, pretrained=True)


def test_pretrained_reads_a_local_qwen_directory_and_its_tokenizer(tmp_path, tok, backbone, monkeypatch):
    """A directory as Qwen ships it (Qwen2_5_VLForConditionalGeneration + tokenizer files) loads without network."""
    from transformers import Qwen2_5_VLForConditionalGeneration

    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    torch.manual_seed(1)
    full = Qwen2_5_VLForConditionalGeneration(qwen_vl_config(TEXT, VISION, special_token_ids(tok)))
    full.save_pretrained(tmp_path)
    tok.save_pretrained(tmp_path)
    loaded = QwenVLBackbone(TEXT, VISION, token_ids=special_token_ids(tok), pretrained=True, path=tmp_path)
    for (k, v), (k2, v2) in zip(full.model.state_dict().items(), loaded.eagle_model.state_dict().items()):
        assert k == k2 and torch.equal(v, v2), k
    tok2 = load_tokenizer(tmp_path, pretrained=True)
    assert tok2.get_vocab() == tok.get_vocab() and tok2.padding_side == "left"
    with pytest.raises(ValueError, match="does not match the configured backbone.*hidden_size"):
        QwenVLBackbone({**TEXT, "hidden_size": 128}, VISION, pretrained=True, path=tmp_path)
