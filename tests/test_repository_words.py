"""The repository speaks about the product, not about how it was made: no citation of a design document that is not
in it, no tracker numbers or work sessions, no path outside the checkout. Code comments cite docs/design.md."""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
WHERE = ["src", "conf", "tests", "scripts", "bench", "docs", "pyproject.toml", "README.md"]
#: pattern -> why it is refused (spelled in pieces so that this file does not match itself)
FORBIDDEN = {
    r"DESIGN(\.md)? ?" + "§": "cite docs/design.md §N (the design document in the repository)",
    r"\b[Ii]ssue #?\d+": "tracker numbers mean nothing to a reader of the code",
    r"\b[Ss]ession \d+|\b[Tt]his " + "session": "how the work was done is history (CHANGELOG.md), not product text",
    r"\.\./" + "shared": "nothing reads outside the repository (reference data: tests/artifacts/reference/)",
}
TEXT = {".py", ".yaml", ".yml", ".md", ".sh", ".toml", ".txt", ".json", ".cfg", ".ini", ".tsv"}


def _files():
    for entry in WHERE:
        path = REPO / entry
        if path.is_file():
            yield path
        elif path.is_dir():
            yield from (p for p in sorted(path.rglob("*")) if p.is_file() and p.suffix in TEXT
                        and "__pycache__" not in p.parts)


def test_no_words_about_how_the_work_was_done():
    bad = []
    for path in _files():
        for n, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            for pattern, why in FORBIDDEN.items():
                if re.search(pattern, line):
                    bad.append(f"{path.relative_to(REPO)}:{n}: {line.strip()[:100]}  ({why})")
    assert not bad, "\n  " + "\n  ".join(bad)


def test_the_check_finds_what_it_refuses(tmp_path):
    lines = ["see DESIGN " + "§3", "fixed in iss" + "ue 12", "measured in sess" + "ion 7", "read ../" + "shared/x"]
    for line, pattern in zip(lines, FORBIDDEN):
        assert re.search(pattern, line), (pattern, line)
    assert not any(re.search(p, "docs/design.md §3, pytest's session-scoped fixtures") for p in FORBIDDEN)
