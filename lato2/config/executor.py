from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from lato2.config.base import Section


class ExecutorConfig(Section):
    """How ``ingest`` and ``sample`` run their shards (``lato2.distributed``).

    No output depends on it (``dask`` is byte-identical to ``local`` at any shard count), so no
    DVC stage declares this section: changing it never reruns a stage.
    """

    kind: Literal["local", "dask"] = "local"
    # a running dask scheduler, e.g. tcp://10.0.0.5:8786; None starts a LocalCluster of
    # ingest.workers / sample.workers single-threaded worker processes
    scheduler: str | None = None
    # dask: tasks per stage; None = one per worker thread of the cluster
    shard_count: int | None = Field(None, ge=1)

    @field_validator("scheduler")
    @classmethod
    def _address(cls, v: str | None) -> str | None:
        if v is not None and not v.strip():
            raise ValueError("must be a scheduler address such as tcp://host:8786, or null")
        return v
