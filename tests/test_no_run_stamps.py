"""No run stamps in the package: code says *why* it is as it is, history says *when*.

A docstring or comment that names a work session ("session 11", "Sessions 13-14") or a
resolution ("issue 14, resolved in session 15") goes stale the moment the next run moves the
figure, and it means nothing to a reader who never saw that run. The reasons stay in the
code; the runs, their figures and dates live in docs/experiments.md (point there instead).
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

STAMPS = (
    re.compile(r"\bsessions?[\s-]*\d+", re.IGNORECASE),  # session 11, Sessions 9-10, session-7
    re.compile(r"\bissue\s+#?\d+\s*[,;(]?\s*(resolved|fixed|closed)\b", re.IGNORECASE),
)


def find_stamps(root: Path) -> list[str]:
    """``path:line: text`` of every stamp in the .py files under ``root``."""
    hits = []
    for path in sorted(root.rglob("*.py")):
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if any(p.search(line) for p in STAMPS):
                hits.append(f"{path.relative_to(ROOT).as_posix()}:{n}: {line.strip()}")
    return hits


def test_patterns() -> None:
    stamped = ("session 11", "Session 8", "sessions 9-10", "the session-7 move",
               "(docs/experiments.md, Sessions 13-14)", "issue 14, resolved in session 15",
               "issue 13 resolved")  # fmt: skip
    clean = ("a DVC session", "sessionless", "see issue 12", "0.5 sessions", "per session")
    for text in stamped:
        assert any(p.search(text) for p in STAMPS), text
    for text in clean:
        assert not any(p.search(text) for p in STAMPS), text


def test_no_run_stamps_in_lato2() -> None:
    hits = find_stamps(ROOT / "lato2")
    assert not hits, "run stamps in lato2/ (say why; history goes in docs/experiments.md):\n" + (
        "\n".join(hits)
    )
