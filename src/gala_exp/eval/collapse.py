"""Does the latent carry each sample's motion? The stage-1 collapse checks (docs/design.md §8).

From the validation diagnostics a run logs (``val/<metric>_{pred,copy,shuffled}`` and
``val/codebook/<book>/perplexity``), one :class:`Check` per criterion:

- ``<metric>: pred < copy``: the decoder's error with the sample's own codes is at least ``margin`` (relative)
  below the copy-the-start baseline;
- ``<metric>: pred < shuffled``: ... and at least ``margin`` below the same decoder fed another episode's codes
  (``pred ≈ shuffled`` is collapse: the decoder ignores the codes and predicts the mean motion);
- ``<book> perplexity``: at least :data:`MIN_PERPLEXITY` codes' worth of usage (3 of 16 visual, 2 of 8 geometric).

``margin`` makes "clearly below" a number: 5% by default. The Chamfer resampling noise floor at 256 points is about
0.008, far below the gaps a used geometric latent shows (pred ~0.02 against copy ~0.04).

``python -m gala_exp.eval.collapse <run dir or metrics.json> ...`` prints the table for finished runs.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = ["DEFAULT_MARGIN", "MIN_PERPLEXITY", "Check", "collapse_checks", "format_checks", "main"]

#: Minimum codebook perplexity per codebook (3 of 16 visual codes, 2 of 8 geometric codes).
MIN_PERPLEXITY: dict[str, float] = {"visual": 3.0, "geometric": 2.0}
#: "Clearly below": pred must be at least this fraction below copy and shuffled.
DEFAULT_MARGIN = 0.05
_ERROR_METRICS = ("visual", "chamfer", "keypoints", "native")


@dataclass(frozen=True)
class Check:
    """One criterion: ``value`` compared with ``threshold`` (``value < threshold`` or, for perplexity, ``>=``).

    For the error checks ``threshold = (1 - margin) * reference`` (the copy or shuffled error), and the printed line
    shows both, e.g. ``pred < shuffled: 0.0210 < 0.95 x 0.0234 (-10.4%)``."""

    name: str
    value: float
    threshold: float
    passed: bool
    reference: float | None = None
    margin: float | None = None

    def __str__(self) -> str:
        head = f"{'PASS' if self.passed else 'FAIL'}  {self.name}: {self.value:.4g}"
        if "perplexity" in self.name:
            return f"{head} >= {self.threshold:.4g}"
        if self.reference is None or self.margin is None:
            return f"{head} < {self.threshold:.4g}"
        change = f"{100.0 * (self.value / self.reference - 1.0):+.1f}%" if self.reference > 0 else "n/a"
        return f"{head} < {1.0 - self.margin:.2f} x {self.reference:.4g} ({change})"


def collapse_checks(metrics: Mapping[str, float], *, prefix: str = "val/", margin: float = DEFAULT_MARGIN,
                    min_perplexity: Mapping[str, float] | None = None) -> list[Check]:
    """Every check the logged ``metrics`` allow (a branch a model lacks adds none). Raises ValueError if the
    metrics hold no diagnostics at all (a run that never validated) or a value is not finite."""
    if not 0.0 <= margin < 1.0:
        raise ValueError(f"margin must lie in [0, 1), got {margin}")
    floors = {**MIN_PERPLEXITY, **dict(min_perplexity or {})}
    checks: list[Check] = []

    def value(key: str) -> float:
        v = float(metrics[key])
        if not math.isfinite(v):
            raise ValueError(f"{key} is {v}: the run's diagnostics are not finite")
        return v

    for name in _ERROR_METRICS:
        keys = [f"{prefix}{name}_{k}" for k in ("pred", "copy", "shuffled")]
        if not all(k in metrics for k in keys):
            continue
        pred, copy, shuffled = (value(k) for k in keys)
        for what, ref in (("copy", copy), ("shuffled", shuffled)):
            bound = (1.0 - margin) * ref
            checks.append(Check(f"{name}: pred < {what}", pred, bound, pred < bound, reference=ref, margin=margin))
    for book, floor in floors.items():
        key = f"{prefix}codebook/{book}/perplexity"
        if key in metrics:
            v = value(key)
            checks.append(Check(f"{book} perplexity", v, float(floor), v >= floor))
    if not checks:
        raise ValueError(f"no collapse diagnostics under {prefix!r} (keys like {prefix}visual_pred): did the run "
                         "validate?")
    return checks


def format_checks(checks: Sequence[Check], margin: float = DEFAULT_MARGIN) -> str:
    """The checks as lines, with the margin stated."""
    head = f"latent checks (pred at least {margin:.0%} below copy and shuffled; codebook perplexity floors):"
    return "\n".join([head, *(f"  {c}" for c in checks)])


def _load(path: Path) -> Mapping[str, float]:
    file = path / "metrics.json" if path.is_dir() else path
    if not file.exists():
        raise FileNotFoundError(f"{file} does not exist (give a run directory or its metrics.json)")
    record = json.loads(file.read_text())
    return record.get("metrics", record)


def main(argv: Sequence[str] | None = None) -> int:
    """CLI: the checks of each run given; exit status 1 if any check fails (2 for bad arguments)."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m gala_exp.eval.collapse",
                                     description="The stage-1 collapse checks of finished runs (docs/design.md §8).")
    parser.add_argument("runs", nargs="+", metavar="RUN", help="a run directory or its metrics.json")
    args = parser.parse_args(sys.argv[1:] if argv is None else list(argv))
    ok = True
    for arg in args.runs:
        checks = collapse_checks(_load(Path(arg)))
        print(f"{arg}\n{format_checks(checks)}")
        ok &= all(c.passed for c in checks)
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
