"""The Dask cluster a TIN run works on: a LocalCluster by default, a running scheduler when given."""

from __future__ import annotations

import contextlib
import gc
import logging
import os
import resource
from collections.abc import Iterator

from ..errors import MissingDependencyError, ScanmeshError

HINT = "pip install scanmesh[tin]"

# glibc's malloc in the LocalCluster's workers, bytes. Dask sets MALLOC_TRIM_THRESHOLD_ to
# 64 KiB, which also pins the mmap threshold at 128 KiB: every array of a tile (megabytes)
# is then a fresh mapping, faulted in page by page. With blocks up to 16 MiB served from
# the heap, the 32 tiles of 1e7 survey points took 2.08 M page faults and 21.4 s in one
# process, against 0.05 M and 15.8 s, for 297 against 317 MB peak.
WORKER_MALLOC = {"MALLOC_MMAP_THRESHOLD_": 16 << 20, "MALLOC_TRIM_THRESHOLD_": 64 << 20}


def distributed():
    """The ``dask.distributed`` module, or MissingDependencyError naming the extra."""
    try:
        import dask.distributed
    except ImportError:
        raise MissingDependencyError("scanmesh tin needs dask.distributed", hint=HINT) from None
    return dask.distributed


@contextlib.contextmanager
def open_client(client=None, *, scheduler: str | None = None, workers: int | None = None, memory_limit: str | int = "1GB") -> Iterator:
    """Yield a ``dask.distributed.Client``: ``client`` itself when given, else one connected to
    ``scheduler`` (an address such as ``tcp://host:8786``), else a LocalCluster of ``workers``
    single-threaded worker processes (default: the machine's cores) with ``memory_limit``
    each. Clients and clusters made here are closed on exit."""
    if client is not None:
        yield client
        return
    dd = distributed()
    if scheduler is not None:
        try:
            made = dd.Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise ScanmeshError(f"cannot reach the Dask scheduler at {scheduler} ({exc})", hint="check the address and that the scheduler runs") from None
        with made:
            yield made
        return
    n = workers or os.cpu_count() or 1
    if n < 1:
        raise ScanmeshError(f"--workers must be at least 1, got {n}")
    import dask

    with dask.config.set({f"distributed.nanny.pre-spawn-environ.{k}": v for k, v in WORKER_MALLOC.items()}):
        cluster = dd.LocalCluster(
            n_workers=n, threads_per_worker=1, memory_limit=memory_limit, processes=True, dashboard_address=":0", silence_logs=logging.CRITICAL
        )
    with cluster, dd.Client(cluster) as made:
        yield made
        # The workers end with the cluster: spare each interpreter's last collection over
        # every object numba, scipy and Dask made (closing 0.75 -> 0.12 s on two workers);
        # a worker that cannot be reached just ends as it would have.
        made.run(gc.freeze, on_error="ignore")


def peak_rss() -> int:
    """This process's peak resident memory so far, bytes."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def worker_peaks(client) -> list[int]:
    """Each worker process's peak resident memory so far, bytes, in worker-address order."""
    peaks = client.run(peak_rss)
    return [peaks[k] for k in sorted(peaks)]
