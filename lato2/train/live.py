"""dvclive metrics whose step axis is the optimizer step, safe across kill + resume.

Rows logged after the last checkpoint belong to updates that the resumed run will redo, so on
resume they are cut from every ``plots/metrics/*.tsv`` before logging continues; the curves that
``dvc plots show`` draws then equal those of an uninterrupted run.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Mapping
from pathlib import Path

from dvclive import Live

from lato2.utils.atomic import write_text


def truncate_metrics(live_dir: str | Path, last_step: int) -> None:
    """Drop rows with ``step > last_step`` from every dvclive metric history under ``live_dir``."""
    for tsv in sorted((Path(live_dir) / "plots" / "metrics").rglob("*.tsv")):
        rows = list(csv.DictReader(tsv.read_text().splitlines(), delimiter="\t"))
        if not rows or "step" not in rows[0]:
            continue
        keep = [r for r in rows if int(r["step"]) <= last_step]
        if len(keep) == len(rows):
            continue
        buf = io.StringIO()
        writer = csv.DictWriter(buf, list(rows[0]), delimiter="\t", lineterminator=os.linesep)
        writer.writeheader()
        writer.writerows(keep)
        write_text(tsv, buf.getvalue())


class LiveLogger:
    """Thin dvclive wrapper: ``log(step, metrics)`` writes one row per metric at that step."""

    def __init__(self, live_dir: str | Path, resume_step: int | None) -> None:
        if resume_step is not None:
            truncate_metrics(live_dir, resume_step)
        self.live = Live(
            dir=str(live_dir), resume=resume_step is not None, save_dvc_exp=False, dvcyaml=None
        )

    def log(self, step: int, metrics: Mapping[str, float]) -> None:
        self.live.step = step
        for name, value in sorted(metrics.items()):
            self.live.log_metric(name, float(value))
        self.live.make_summary()

    def close(self) -> None:
        self.live.end()
