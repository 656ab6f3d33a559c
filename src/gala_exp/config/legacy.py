"""Command-line keys that moved, and the check run.py makes before Hydra composes.

Hydra rejects an override of a key that no longer exists without saying where its value went; this check fails
first, naming the new key. `anti_collapse.<switch>` (a top-level side channel that experiment=stage1 set) became
the recipe group: `recipe.<switch>`, with the whole recipe chosen as `recipe=stage1_paper | stage1_cpu`.
"""

from __future__ import annotations

from collections.abc import Iterable

# Old dotted key -> new dotted key. A key listed here matches itself and every key below it.
MOVED_KEYS: dict[str, str] = {
    "anti_collapse": "recipe",
    "anti_collapse.motion_tokens": "recipe.motion_tokens",
    "anti_collapse.point_decoder_start_tokens": "recipe.point_decoder_start_tokens",
    "anti_collapse.point_decoder_latent_norm": "recipe.point_decoder_latent_norm",
    "anti_collapse.cosine_codes": "recipe.cosine_codes",
    "anti_collapse.dead_code_threshold": "recipe.dead_code_threshold",
    "anti_collapse.visual_entropy_weight": "recipe.visual_entropy_weight",
    "anti_collapse.geometric_entropy_weight": "recipe.geometric_entropy_weight",
    "anti_collapse.visual_decoder_film": "recipe.visual_decoder_film",
    "anti_collapse.visual_encoder_frozen": "recipe.visual_encoder_frozen",
    "anti_collapse.visual_encoder_channels": "recipe.visual_encoder_channels",
}
# What to say besides the new key, per old top-level node.
HINTS: dict[str, str] = {
    "anti_collapse": "the stage-1 switches are the recipe group now: recipe=stage1_cpu (experiment=stage1's) or "
                     "recipe=stage1_paper (the default), conf/recipe/",
}


class MovedOverrideError(ValueError):
    """A command-line override names a key that moved (the message names the new key)."""


def _key_of(override: str) -> str | None:
    """The dotted key an override sets (`+a.b=1`, `++a.b=1`, `~a.b`, `a.b=1`), or None for a flag (`-m`, `--cfg`)."""
    if override.startswith("-"):
        return None
    key = override.split("=", 1)[0].lstrip("+~")
    return key.split("@", 1)[0] or None


def new_key_of(key: str) -> str | None:
    """The key that replaced `key` (itself or its nearest listed parent moved), or None when it did not move."""
    parts = key.split(".")
    for n in range(len(parts), 0, -1):
        head = ".".join(parts[:n])
        if head in MOVED_KEYS:
            return ".".join([MOVED_KEYS[head], *parts[n:]])
    return None


def check_overrides(overrides: Iterable[str]) -> None:
    """Raise MovedOverrideError for the first override whose key moved, naming the new key and the new override."""
    for override in overrides:
        key = _key_of(override)
        new = new_key_of(key) if key else None
        if new is None:
            continue
        suggestion = new + override.lstrip("+~")[len(key):]  # the new keys always exist: set them, never add (+)
        hint = HINTS.get(key.split(".", 1)[0], "")
        raise MovedOverrideError(f"the override {override!r} names {key!r}, which moved to {new!r}: use "
                                 f"{suggestion!r}" + (f" ({hint})" if hint else ""))


def exit_on_moved_overrides(overrides: Iterable[str]) -> None:
    """run.py's check: print the MovedOverrideError message to stderr and exit with status 1."""
    try:
        check_overrides(overrides)
    except MovedOverrideError as exc:
        raise SystemExit(f"error: {exc}") from None
