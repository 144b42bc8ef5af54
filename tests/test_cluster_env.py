"""The local cluster's workers run without Dask's fixed malloc trim threshold (it makes a
chunk's many small numpy arrays go to mmap and back: 18% slower chunks, measured), and keep
the rest of Dask's worker environment."""

from __future__ import annotations

import os

from rimp_arm.studies.cluster import _worker_environ, close, connect


def _environ(names):
    return {n: os.environ.get(n) for n in names}


def test_local_workers_run_without_the_fixed_trim_threshold():
    client, cluster = connect(None, 1)
    try:
        (env,) = client.run(_environ, ["MALLOC_TRIM_THRESHOLD_", "OMP_NUM_THREADS"]).values()
    finally:
        close(client, cluster)
    assert env["MALLOC_TRIM_THRESHOLD_"] is None
    assert env["OMP_NUM_THREADS"] == "1"  # the rest of Dask's environment is kept


def test_worker_environ_drops_only_the_trim_threshold():
    import dask

    with dask.config.set(
        {"distributed.nanny.pre-spawn-environ": {"A": 1, "MALLOC_TRIM_THRESHOLD_": 65536}}
    ):
        assert _worker_environ() == {"distributed.nanny.pre-spawn-environ": {"A": 1}}
