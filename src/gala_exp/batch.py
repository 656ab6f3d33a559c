"""The batch contract shared by data, models and evaluation (DESIGN §3).

It sits below every package of gala_exp: it imports nothing of the project, so `models/` and `eval/` can depend on
it without depending on `data/`.
"""

from __future__ import annotations

#: Hand slot order of every per-hand tensor (axis "left|right" in the shapes below), of the embodiment registry's
#: sides and of the probe's streams.
SIDES: tuple[str, str] = ("left", "right")

__all__ = ["SIDES"]
