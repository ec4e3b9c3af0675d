"""Scale-out of the sharded preprocessing stages onto a Dask ``distributed`` cluster.

``executor`` is generic (imports only the standard library and, lazily, ``distributed``);
``stages`` wires ``ingest`` and ``sample`` to it.
"""
