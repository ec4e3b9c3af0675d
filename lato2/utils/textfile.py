"""Reading a text document (params YAML, model JSON) whose parse error is a user's error."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any


def parse_text(
    path: Path,
    parse: Callable[[str], Any],
    invalid: type[Exception],
    error: type[Exception],
    fmt: str,
) -> Any:
    """``parse`` of the file's text; a parse error (``invalid``) becomes one line, ``error``
    "<path> is not valid <fmt>: ...", without the parser's traceback."""
    try:
        return parse(path.read_text())
    except invalid as exc:
        raise error(f"{path} is not valid {fmt}: {exc}") from None
