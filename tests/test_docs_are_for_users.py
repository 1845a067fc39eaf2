"""The documentation is for users: no development history (issue numbers, times of day, commit hashes,
sessions, who did what) in README.md and docs/."""
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
HISTORY = [
    (re.compile(r"\b[Ii]ssues? #?\d+"), "an issue number"),
    (re.compile(r"\bUTC\b"), "a time of day"),
    (re.compile(r"\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*\d)[0-9a-f]{7,40}\b"), "a commit hash"),
    (re.compile(r"\b(this|previous|earlier|last) session\b|\bsessions?\b", re.I), "a session"),
    (re.compile(r"\b(engineers?|the lead)\b", re.I), "who did it"),
]


@pytest.mark.parametrize("path", DOCS, ids=lambda p: p.name)
def test_no_development_history(path):
    found = [f"{path.name}:{n}: {what}: {m.group(0)!r}" for n, line in enumerate(path.read_text().splitlines(), 1)
             for pattern, what in HISTORY for m in [pattern.search(line)] if m]
    assert found == []
