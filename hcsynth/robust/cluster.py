"""Running the robustness chunks on Dask (``dask.distributed``), imported only when asked
for: ``pip install hcsynth[cluster]``.

``--workers K`` starts a LocalCluster of K single-threaded worker processes bound to
127.0.0.1 (no dashboard); ``--scheduler ADDRESS`` uses an existing cluster. Chunks are
submitted by sample range with deterministic keys; a worker lost mid-run has its
chunks retried by Dask, and the result (assembled in index order) is the same.
"""

from __future__ import annotations

import logging

from ..errors import SpecError
from .chunk import chunks, run_chunk

CONNECT_TIMEOUT_S = 3


def _dask():
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise SpecError("<arguments>", "--workers/--scheduler", "no dask.distributed in this environment",
                        "pip install 'hcsynth[cluster]' (dask[distributed])") from None
    return Client, LocalCluster, as_completed


def run_on_cluster(spec, samples: int, workers: int, scheduler: str | None, engine: str, say,
                   linear: bool = True) -> tuple[list, int]:
    """The chunks' results in index order, and the number of workers that ran them."""
    Client, LocalCluster, as_completed = _dask()
    cluster = None
    if scheduler:
        if not isinstance(scheduler, str) or "://" not in scheduler:
            raise SpecError("<arguments>", "--scheduler", repr(scheduler), "an address like tcp://host:8786")
        try:
            client = Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S}s")
        except (OSError, TimeoutError, ValueError) as e:
            raise SpecError("<arguments>", "--scheduler", f"{scheduler!r} unreachable ({e.__class__.__name__})",
                            "the address of a running Dask scheduler") from None
    else:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None, silence_logs=logging.CRITICAL)
        client = Client(cluster)
    try:
        n_workers = max(1, len(client.scheduler_info().get("workers", {})))
        ranges = chunks(samples, n_workers)
        say(f"robustness: {len(ranges)} chunks on {n_workers} Dask workers")
        remote = client.scatter(spec, broadcast=True)
        tag = f"hcsynth-robustness-{spec.sha256()[:16]}-{engine}-{int(linear)}"
        futures = [client.submit(run_chunk, remote, a, b, engine, linear, key=f"{tag}-{a}-{b}", retries=3)
                   for a, b in ranges]
        done = 0
        for _ in as_completed(futures):
            done += 1
            say(f"robustness: {done}/{len(ranges)} chunks")
        return [f.result() for f in futures], n_workers
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
