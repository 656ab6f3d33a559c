"""Stage 2's batch transforms (gala_exp.processors.stage2) against closed forms and brute force: the instruction text,
the sin/cos state encoding, per-key action normalisation, and the GR-1 ego-view crop (RoboCasa's letterbox, as fractions
of the frame) with its training-time randomness."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gala_exp.processors.stage2 import (PAD_DIM, RELEASED_ACTION_KEYS, ActionNormalizer, GR1VideoTransform, encode_state,
                                  instruction_text)

KEYS = [("right_arm", 7), ("right_hand", 6), ("left_arm", 7), ("left_hand", 6), ("waist", 3)]


def test_instruction_text_strips_the_prefix():
    assert instruction_text("unlocked_waist: pick the can from the plate") == "pick the can from the plate"
    assert instruction_text("pick the can") == "pick the can"
    assert instruction_text("a: b: c") == "b: c"  # only the first ':' is the prefix's
    with pytest.raises(ValueError, match="empty instruction"):
        instruction_text("unlocked_waist:  ")
    assert tuple(k for k, _ in KEYS) == RELEASED_ACTION_KEYS


def test_state_is_sin_then_cos_per_key_padded_to_128():
    g = torch.Generator().manual_seed(0)
    s = torch.randn(4, 29, generator=g, dtype=torch.float64) * 2
    mask = torch.ones(4, 29, dtype=torch.bool)
    mask[1, 8] = False  # right_hand[1] of sample 1 unknown
    s[1, 8] = float("nan")
    out, m = encode_state(s, mask, KEYS)
    assert out.shape == m.shape == (4, PAD_DIM)
    ref = []
    i = 0
    for _, d in KEYS:  # brute force in numpy
        v = s[:, i:i + d].numpy()
        ref += [np.sin(v), np.cos(v)]
        i += d
    ref = np.nan_to_num(np.concatenate(ref, 1), nan=0.0)
    assert np.allclose(out[:, :58].numpy(), ref, atol=1e-6) and not out[:, 58:].any() and not m[:, 58:].any()

    # right_hand's sin block starts at 14 (after right_arm's sin 7 + cos 7), its cos block at 20
    assert not m[1, 14 + 1] and not m[1, 14 + 6 + 1] and out[1, 14 + 1] == 0 and out[1, 14 + 6 + 1] == 0
    assert m.sum() == 4 * 58 - 2
    with pytest.raises(ValueError, match="not finite"):
        encode_state(s, None, KEYS)
    with pytest.raises(ValueError, match="do not fit"):
        encode_state(torch.zeros(1, 70), None, [("a", 70)])


def test_action_normalizer_matches_numpy_and_round_trips():
    g = np.random.default_rng(0)
    scale = np.linspace(0.1, 3.0, 29)
    a = g.normal(size=(500, 29)) * scale + np.linspace(-1, 1, 29)
    mask = g.uniform(size=a.shape) > 0.1
    a[~mask] = 1e9  # invalid entries must not enter the statistics
    a[:, 28] = 0.5  # a constant dim: std 0, only centred
    mask[:, 28] = True
    norm = ActionNormalizer.fit(a, mask, KEYS)
    for j, (k, d) in enumerate(KEYS):
        off = sum(dd for _, dd in KEYS[:j])
        for c in range(d):
            col = a[mask[:, off + c], off + c]
            assert norm.mean[k][c] == pytest.approx(col.mean(), rel=1e-9, abs=1e-12)
            assert norm.std[k][c] == pytest.approx(col.std(), rel=1e-9, abs=1e-12)
    x = torch.as_tensor(np.where(mask, a, 0.0)[:16].reshape(1, 16, 29))
    z, zm = norm.normalize(x, torch.as_tensor(mask[:16].reshape(1, 16, 29)))
    assert z.shape == (1, 16, PAD_DIM) and not zm[..., 29:].any() and not z[..., 29:].any()
    back = norm.denormalize(z)
    m = zm[..., :29]
    assert torch.allclose(back[m].double(), x[m], rtol=1e-5, atol=1e-5)
    assert torch.allclose(z[..., 28][m[..., 28]], torch.zeros(()))  # the constant dim: centred, not divided by 0
    again = ActionNormalizer.from_dict(norm.to_dict())
    assert torch.equal(again.normalize(x)[0], norm.normalize(x)[0])
    assert set(norm.split(back)) == set(RELEASED_ACTION_KEYS) and norm.split(back)["waist"].shape == (1, 16, 3)
    with pytest.raises(ValueError, match="no valid value"):
        ActionNormalizer.fit(a, np.zeros_like(mask), KEYS)
    with pytest.raises(ValueError, match=r"mean\['waist'\] must be 3"):
        ActionNormalizer(KEYS, {**norm.mean, "waist": np.zeros(2)}, norm.std)


def letterboxed(H: int, W: int, seed: int = 0) -> torch.Tensor:
    """A RoboCasa-style frame: black bars above and below, random content in rows [43/256, 211/256) of H."""
    g = torch.Generator().manual_seed(seed)
    img = torch.zeros(2, 3, H, W, dtype=torch.uint8)
    top, bottom = int(np.floor(43 / 256 * H + 0.5)), int(np.floor(211 / 256 * H + 0.5))
    img[:, :, top:bottom] = torch.randint(20, 256, (2, 3, bottom - top, W), generator=g, dtype=torch.uint8)
    return img


@pytest.mark.parametrize("H", [256, 128, 100])
def test_eval_crop_is_the_content_centre_crop_resized(H):
    img = letterboxed(H, H)
    tf = GR1VideoTransform()
    out = tf(img, train=False)
    assert out.shape == (2, 3, 224, 224) and out.dtype == torch.float32
    top, bottom = int(np.floor(43 / 256 * H + 0.5)), int(np.floor(211 / 256 * H + 0.5))
    content = img[:, :, top:bottom].float() / 255
    h, w = content.shape[-2:]
    ch, cw = round(0.95 * h), round(0.95 * w)
    oy, ox = (h - ch) // 2, (w - cw) // 2
    ref = torch.nn.functional.interpolate(content[:, :, oy:oy + ch, ox:ox + cw], size=(224, 224), mode="bilinear",
                                          antialias=True, align_corners=False)
    assert torch.allclose(out, ref.clamp(0, 1), atol=1e-6)
    assert out.amin() > 0.05  # no letterbox row survived (content values are >= 20/255)


def test_training_crops_are_random_seeded_and_jittered():
    img = letterboxed(256, 256)
    plain = GR1VideoTransform(brightness=0, contrast=0, saturation=0, hue=0)
    a = plain(img, train=True, generator=torch.Generator().manual_seed(1))
    b = plain(img, train=True, generator=torch.Generator().manual_seed(1))
    c = plain(img, train=True, generator=torch.Generator().manual_seed(2))
    assert torch.equal(a, b) and not torch.equal(a, c)
    assert a.amin() > 0.05  # a random crop stays inside the content
    # zero-strength jitter is the identity; the default one changes colours but keeps the range
    x = plain(img, train=False)
    assert torch.allclose(plain.jitter(x, torch.Generator().manual_seed(0)), x, atol=1e-5)
    j = GR1VideoTransform().jitter(x, torch.Generator().manual_seed(0))
    assert j.min() >= 0 and j.max() <= 1 and (j - x).abs().mean() > 0.01
    # a hue rotation keeps grey pixels grey (luma only)
    grey = torch.full((1, 3, 8, 8), 0.5)
    hue_only = GR1VideoTransform(brightness=0, contrast=0, saturation=0, hue=0.5)
    assert torch.allclose(hue_only.jitter(grey, torch.Generator().manual_seed(3)), grey, atol=1e-5)
    with pytest.raises(ValueError, match="uint8"):
        plain(img.float(), train=False)


def test_a_dimension_below_min_std_is_only_centred():
    import numpy as np

    from gala_exp.processors.stage2 import ActionNormalizer

    g = np.random.default_rng(0)
    a = np.concatenate([g.normal(0.5, 0.3, (500, 2)), g.normal(-1.0, 3e-4, (500, 1))], axis=1)
    keys = [("arm", 2), ("hand", 1)]
    loose = ActionNormalizer.fit(a, None, keys)  # the default floor: the still hand's jitter becomes unit variance
    floor = ActionNormalizer.fit(a, None, keys, min_std=0.01)
    x = torch.from_numpy(a[:4]).float()
    z_loose, _ = loose.normalize(x)
    z_floor, _ = floor.normalize(x)
    torch.testing.assert_close(z_floor[:, :2], z_loose[:, :2])
    torch.testing.assert_close(z_floor[:, 2], (x[:, 2] - float(a[:, 2].mean())), atol=1e-6, rtol=0)
    assert float(z_loose[:, 2].abs().max()) > 0.3  # amplified noise without the floor
    back = ActionNormalizer.from_dict(floor.to_dict())
    torch.testing.assert_close(back.denormalize(z_floor), x, atol=1e-6, rtol=0)
