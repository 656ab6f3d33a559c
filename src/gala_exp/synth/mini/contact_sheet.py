"""A labelled PNG of a few frames of every camera of every source: the corpus at a glance."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

__all__ = ["contact_sheet"]


def contact_sheet(root: str | os.PathLike, out: str | os.PathLike, sources: Sequence[str], *, episodes: int = 2,
                  frames: int = 3, scale: int = 2) -> Path:
    """A labelled PNG of `frames` frames (first, middle, last) of the first `episodes` episodes of every camera
    of every source (`root/<source>`, in the order of `sources`): one row per (source, camera, episode)."""
    from PIL import Image, ImageDraw

    from gala_exp.lerobot import open_dataset

    rows = []
    for name in sources:
        ds = open_dataset(Path(root) / name)
        for key in ds.all_video_keys:
            for ep in ds.episodes[:episodes]:
                idx = np.unique(np.linspace(0, ep.length - 1, frames).round().astype(int))
                imgs = ds.get_video_frames(ep.episode_index, idx, key)
                label = f"{name} | {key.split('.')[-1]} | ep {ep.episode_index}: {ep.tasks[0] if ep.tasks else ''}"
                rows.append((label, np.concatenate(list(imgs), axis=1)))
        ds.close()
    width = max(r.shape[1] for _, r in rows) * scale
    band = 14
    sheet = Image.new("RGB", (width, sum(r.shape[0] * scale + band for _, r in rows)), (255, 255, 255))
    draw = ImageDraw.Draw(sheet)
    y = 0
    for label, img in rows:
        draw.text((3, y + 1), label, fill=(0, 0, 0))
        pic = Image.fromarray(img).resize((img.shape[1] * scale, img.shape[0] * scale), Image.NEAREST)
        sheet.paste(pic, (0, y + band))
        y += img.shape[0] * scale + band
    out = Path(out)
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}.png")
    sheet.save(tmp)
    os.replace(tmp, out)
    return out
