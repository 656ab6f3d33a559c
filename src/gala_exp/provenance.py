"""What code made a result: the git commit a run's ``metrics.json`` and a zoo card's ``code_version`` record.

A leaf module (standard library only), so that both the tasks (run bookkeeping) and the zoo (a store that imports
no task) can ask it.
"""

from __future__ import annotations

import os
import subprocess
from collections.abc import Sequence
from pathlib import Path

__all__ = ["git_sha", "package_versions"]

#: what a closed-loop or training result depends on beyond the code (those installed are recorded)
PACKAGES = ("numpy", "torch", "mujoco", "robosuite", "gymnasium", "pyzmq", "msgpack", "msgpack-numpy", "transformers",
            "tokenizers", "robocasa", "gala-exp")


def package_versions(names: Sequence[str] = PACKAGES) -> dict[str, str]:
    """``{name: version}`` of those of ``names`` that are installed, and ``python``."""
    import platform
    from importlib import metadata

    out = {"python": platform.python_version()}
    for n in names:
        try:
            out[n] = metadata.version(n)
        except metadata.PackageNotFoundError:
            continue
    return out


def git_sha(root: str | os.PathLike | None = None, paths: Sequence[str] | None = None) -> str | None:
    """The repository's HEAD commit (with `-dirty` when tracked files have uncommitted changes), or None outside git.

    ``paths``: only changes under these (repository-relative) paths count as dirty, e.g. the code that built a zoo
    entry (:data:`gala_exp.zoo.store.CODE_PATHS`), so that entries published one after another do not mark each
    other dirty. None: any tracked file."""
    root = Path(root or os.environ.get("GALA_ROOT", ".")).resolve()
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True,
                             timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", *(paths or [])],
                               cwd=root, capture_output=True, text=True, check=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return sha + ("-dirty" if dirty else "")
