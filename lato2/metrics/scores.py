"""The base of every score record, so each one serialises to JSON the same way."""

from __future__ import annotations

from dataclasses import asdict


class Scores:
    """Mixin for frozen score dataclasses: ``as_dict`` gives the fields for a metrics JSON."""

    def as_dict(self) -> dict[str, float | int]:
        return asdict(self)  # every subclass is a dataclass
