"""The one progress-bar factory for the stage loops (pmap, isolated_map)."""

from __future__ import annotations

from tqdm import tqdm


class _Bar(tqdm):
    monitor_interval = 0  # no monitor thread: callers may fork while the bar is alive


def progress(total: int, desc: str, unit: str = "item") -> tqdm:
    """A bar on stderr that is safe to hold open across ``fork``; use it as a context."""
    return _Bar(total=total, desc=desc, unit=unit, dynamic_ncols=True, mininterval=1.0)
