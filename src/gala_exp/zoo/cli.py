"""``python -m gala_exp.zoo``: list, verify and show the zoo's entries (see ``zoo/README.md``).

::

    python -m gala_exp.zoo list            # name, arch, data, size, key metrics, license
    python -m gala_exp.zoo verify [NAME]   # every card's (or one card's) weights and fingerprint hashes; exit 1 on a
                                           # failure
    python -m gala_exp.zoo show NAME       # the card, where its weights are, whether they verify
    python -m gala_exp.zoo fingerprint [NAME]  # re-measure every (or one) entry's stored fingerprint; exit 1 on a
                                               # mismatch

``list``, ``verify`` and ``show`` read cards and hash files only: they import no torch, so they answer at once.
``fingerprint`` loads the models. Writing a fingerprint needs the data (``python -m gala_exp.tasks.publish
fingerprint NAME``: the zoo imports no task).
"""

from __future__ import annotations

import argparse
import builtins
import sys
from collections.abc import Sequence
from pathlib import Path

from gala_exp.zoo.card import Card, CardError, dump_card
from gala_exp.zoo.store import IntegrityError, UnknownEntryError, card, list, verify, zoo_root

__all__ = ["KEY_METRICS", "main"]

#: Metrics the ``list`` table shows first, when a card has them (the collapse diagnostics of docs/design.md §8).
KEY_METRICS = ("closed_loop/success",  # stage 2 in closed loop (gala_exp.tasks.publish.closed_loop_metrics)
               "chamfer_pred", "chamfer_shuffled", "keypoints_pred", "native_pred", "visual_pred",
               "pos_err_m", "rot_err_deg", "finger_err_rad", "gripper_err_opening", "finger_err_m",
               # stage 2 (gala_exp.eval.vla_offline): the denoised error beside its two baselines
               "denoised_action_mse", "baseline_copy_state_mse", "baseline_mean_action_mse")


def _human_size(n: int) -> str:
    if n < 1024:
        return f"{n} B"
    size, unit = n / 1024, "KB"
    for bigger in ("MB", "GB"):
        if size < 1024:
            break
        size, unit = size / 1024, bigger
    return f"{size:.1f} {unit}"


def _key_metrics(c: Card, limit: int = 3) -> str:
    order = {k: i for i, k in enumerate(KEY_METRICS)}
    ms = sorted(c.metrics, key=lambda m: order.get(m.name, len(order)))[:limit]
    return ", ".join(f"{m.name}={m.value:.4g}" for m in ms) or "-"


def _table(rows: Sequence[Sequence[str]], header: Sequence[str]) -> str:
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join([fmt.format(*header), fmt.format(*("-" * w for w in widths)),
                      *(fmt.format(*map(str, r)) for r in rows)])


def _cli_list(root: Path) -> int:
    names = list(zoo_dir=root)
    if not names:
        print(f"no cards in {root} (publish one: python run.py experiment=zoo_publish model=<arch>)")
        return 0
    rows, status = [], 0
    for n in names:
        try:
            c = card(n, zoo_dir=root)
        except (CardError, OSError) as exc:
            rows.append([n, "?", "?", "?", f"invalid card: {exc}", "?"])
            status = 1
            continue
        rows.append([c.name, c.arch, f"{c.data['dataset']} ({c.data['steps']} steps, seed {c.data['seed']})",
                     _human_size(c.weights.size), _key_metrics(c), c.license])
    print(_table(rows, ["name", "arch", "data", "size", "key metrics", "license"]))
    return status


def _names_or_all(root: Path, names: Sequence[str]) -> list[str]:
    """The names asked for, else every card in ``root`` (saying so when there is none)."""
    names = builtins.list(names) or list(zoo_dir=root)
    if not names:
        print(f"no cards in {root}")
    return names


def _cli_verify(root: Path, names: Sequence[str]) -> int:
    names = _names_or_all(root, names)
    if not names:
        return 0
    failed = 0
    for n in names:
        try:
            path = verify(n, zoo_dir=root)
            c = card(n, zoo_dir=root)
            fp = (f"  {c.fingerprint.file}  sha256 {c.fingerprint.sha256}" if c.fingerprint is not None
                  else "  (no fingerprint)")
            print(f"ok      {n}  {path.name}  sha256 {c.weights.sha256}{fp}")
        except (KeyError, CardError, IntegrityError, OSError) as exc:
            failed += 1
            print(f"FAILED  {n}  {exc}")
    print(f"{len(names) - failed} of {len(names)} verified")
    return 1 if failed else 0


def _cli_show(root: Path, name: str) -> int:
    c = card(name, zoo_dir=root)
    print(dump_card(c.to_dict()).rstrip())
    try:
        path = verify(name, zoo_dir=root)
        print(f"# weights: {path} (verified)")
        return 0
    except (IntegrityError, OSError) as exc:
        print(f"# weights: {exc}")
        return 1


def _cli_fingerprint(root: Path, names: Sequence[str]) -> int:
    import time

    from gala_exp.zoo.fingerprint import FingerprintMismatchError
    from gala_exp.zoo.store import check_fingerprint

    names = _names_or_all(root, names)
    if not names:
        return 0
    failed = 0
    for n in names:
        t = time.perf_counter()
        try:
            dev = check_fingerprint(n, zoo_dir=root)
            key, (worst, rel) = max(dev.items(), key=lambda kv: kv[1][1], default=("-", (0.0, 0.0)))
            print(f"ok      {n}  largest deviation {worst:.3g} = {rel:.3g} of its output's scale ({key})  "
                  f"{time.perf_counter() - t:.2f} s")
        except (KeyError, CardError, IntegrityError, OSError, FingerprintMismatchError) as exc:
            failed += 1
            print(f"FAILED  {n}  {exc}")
    print(f"{len(names) - failed} of {len(names)} fingerprints reproduce")
    return 1 if failed else 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m gala_exp.zoo {list,verify,show,fingerprint}`` (module docstring). Returns the exit status."""
    parser = argparse.ArgumentParser(prog="python -m gala_exp.zoo", description="gala-exp model zoo")
    parser.add_argument("--zoo-dir", default=None, help="zoo directory (default: $GALA_ZOO, else <repo>/zoo)")
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="table of the entries")
    p = sub.add_parser("verify", help="check weights hashes (all entries, or the named ones)")
    p.add_argument("names", nargs="*")
    p = sub.add_parser("show", help="one card, and whether its weights verify")
    p.add_argument("name")
    p = sub.add_parser("fingerprint", help="re-measure the stored fingerprints (all entries, or the named ones); "
                       "write one with `python -m gala_exp.tasks.publish fingerprint NAME`")
    p.add_argument("names", nargs="*")
    args = parser.parse_args(argv)
    root = zoo_root(args.zoo_dir)
    try:
        if args.command == "list":
            return _cli_list(root)
        if args.command == "verify":
            return _cli_verify(root, args.names)
        if args.command == "fingerprint":
            return _cli_fingerprint(root, args.names)
        return _cli_show(root, args.name)
    except (UnknownEntryError, CardError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
