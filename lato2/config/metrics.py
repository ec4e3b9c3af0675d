from __future__ import annotations

from pydantic import Field

from lato2.config.base import Section


class MetricsConfig(Section):
    num_points: int = Field(10000, gt=0, description="surface samples per mesh for CD/HD/NC")
