"""Running the robustness chunks on Dask (``dask.distributed``), imported only when asked
for: ``pip install hcsynth[cluster]``.

``--workers K`` starts a LocalCluster of K single-threaded worker processes bound to
127.0.0.1 (its dashboard on a free port of 127.0.0.1: dask starts one even when told None,
dask/distributed#8136); ``--scheduler ADDRESS`` uses an existing cluster. Chunks are
submitted by sample range with deterministic keys; a worker lost mid-run has its
chunks retried by Dask, and the result (assembled in index order) is the same.
"""

from __future__ import annotations

import logging
import threading

from ..errors import SpecError
from .chunk import chunks, least_chunk, run_chunk

CONNECT_TIMEOUT_S = 3  # Dask's own connect timeout
ANSWER_TIMEOUT_S = 10  # a scheduler that accepted the connection must have answered by then
WORKERS_TIMEOUT_S = 10  # ... and have a worker
STALL_TIMEOUT_S = 300  # a run in which no chunk finishes for this long, and no worker is left, has lost them
LONG_TASK_STALLS = 12  # with workers still up, a task may run this many STALL_TIMEOUT_S (a tune search: minutes)
SCHEMES = ("tcp://",)  # the transports this tool speaks (tls needs certificates; ucx a GPU fabric)


def _dask():
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise SpecError("<arguments>", "--workers/--scheduler", "no dask.distributed in this environment",
                        "pip install 'hcsynth[cluster]' (dask[distributed])") from None
    return Client, LocalCluster


def _bounded(what: str, seconds: float, fn):
    """``fn()`` within ``seconds`` or a SpecError naming --scheduler: a call into a scheduler that
    accepts a connection and never answers must not hang the command (the abandoned call runs in
    a daemon thread); any other failure of the call is reported the same way, in one line."""
    box: dict = {}

    def target():
        try:
            box["value"] = fn()
        except BaseException as e:  # noqa: BLE001 - reported below, never raised through Dask's threads
            box["error"] = e

    t = threading.Thread(target=target, daemon=True, name=f"hcsynth-{what}")
    t.start()
    t.join(seconds)
    if t.is_alive():
        raise SpecError("<arguments>", "--scheduler", f"no answer to {what} within {seconds:g} s",
                        "the address of a running Dask scheduler (tcp://host:port)")
    if "error" in box:
        e = box["error"]
        raise SpecError("<arguments>", "--scheduler", f"{what} failed ({e.__class__.__name__}: "
                        f"{str(e).splitlines()[0][:120] if str(e) else 'no message'})",
                        "the address of a running Dask scheduler (tcp://host:port)") from None
    return box["value"]


def run_on_cluster(spec, samples: int, workers: int, scheduler: str | None, engine: str, say,
                   linear: bool = True, analysis: str = "both") -> tuple[list, int]:
    """The chunks' results in index order, and the number of workers that ran them."""
    def jobs(n_workers):
        ranges = chunks(samples, n_workers, least_chunk(spec, engine, analysis if linear else "simulation"))
        say(f"robustness: {len(ranges)} chunks on {n_workers} Dask workers")
        return [(a, b, engine, linear, analysis) for a, b in ranges]

    tag = f"hcsynth-robustness-{spec.sha256()[:16]}-{engine}-{int(linear)}-{analysis}"
    return map_on_cluster(run_chunk, spec, jobs, workers, scheduler, say, tag, "robustness")


def certify_mapper(workers: int, scheduler: str | None, tag: str):
    """A ``mapper`` for :func:`hcsynth.analysis.certify.certify` that runs its cases on Dask."""
    def mapper(fn, jobs, say):
        shared = jobs[0][0]  # the spec, sent once
        return map_on_cluster(fn, shared, [j[1:] for j in jobs], workers, scheduler, say, tag, "certify")[0]
    return mapper


def map_on_cluster(fn, shared, jobs, workers: int, scheduler: str | None, say, tag: str, what: str):
    """``[fn(shared, *job) for job in jobs]`` on Dask, in order: a LocalCluster of ``workers``
    processes on 127.0.0.1, or the scheduler at ``scheduler`` (tcp:// only, every call bounded in
    time). ``shared`` is sent to every worker once; ``jobs`` is a list, or a function of the
    number of workers giving one. Returns (results, workers)."""
    Client, LocalCluster = _dask()
    cluster = None
    if scheduler:
        if not isinstance(scheduler, str) or not scheduler.startswith(SCHEMES) or len(scheduler) > 300:
            raise SpecError("<arguments>", "--scheduler", repr(scheduler)[:80],
                            "an address like tcp://host:8786 (transport tcp://)")
        client = _bounded("the connection", ANSWER_TIMEOUT_S,
                          lambda: Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S}s"))
        try:
            _bounded("the wait for a worker", WORKERS_TIMEOUT_S + 5,
                     lambda: client.wait_for_workers(1, timeout=WORKERS_TIMEOUT_S))
        except SpecError:
            _bounded("closing", 5, client.close)
            raise SpecError("<arguments>", "--scheduler", f"{scheduler!r}: no worker within {WORKERS_TIMEOUT_S} s",
                            "a scheduler with at least one worker") from None
    else:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address="127.0.0.1:0", silence_logs=logging.CRITICAL)
        client = Client(cluster)
    try:
        n_workers = max(1, len(client.scheduler_info().get("workers", {})))
        todo = jobs(n_workers) if callable(jobs) else list(jobs)
        remote = client.scatter(shared, broadcast=True)
        futures = [client.submit(fn, remote, *job, key=f"{tag}-{i}", retries=3)
                   for i, job in enumerate(todo)]
        _wait_all(client, futures, say, len(todo), what)
        return [f.result() for f in futures], n_workers
    finally:
        try:
            _bounded("closing", 10, client.close)
        finally:
            if cluster is not None:
                cluster.close()


def _wait_all(client, futures, say, total: int, what: str = "robustness") -> None:
    """Wait for every chunk, with progress; a SpecError when none finishes for STALL_TIMEOUT_S
    and no worker is left (the scheduler has none to retry the chunks on), or, with workers up,
    for LONG_TASK_STALLS such periods in a row (a task that long is stuck)."""
    from dask.distributed import wait

    def step(p):
        try:
            return wait(p, timeout=STALL_TIMEOUT_S, return_when="FIRST_COMPLETED")
        except TimeoutError:
            return None

    pending = list(futures)
    done = stalls = 0
    while pending:
        finished = _bounded("the chunks", STALL_TIMEOUT_S + 5, lambda p=pending: step(p))
        if finished is None or not finished.done:
            workers = len(client.scheduler_info().get("workers", {}))
            stalls += 1
            if workers and stalls < LONG_TASK_STALLS:  # a long task on a live worker: wait on
                say(f"{what}: {done}/{total} {'chunks' if what == 'robustness' else 'parts'} "
                    f"(a task running for over {stalls * STALL_TIMEOUT_S} s on {workers} workers)")
                continue
            raise SpecError("<arguments>", "--workers/--scheduler",
                            f"no chunk finished in {stalls * STALL_TIMEOUT_S} s ({workers} workers left)",
                            "a cluster whose workers stay up (a LocalCluster restarts its own)")
        stalls = 0
        for f in finished.done:
            if f.status == "error":
                f.result()  # the chunk's own error (a SpecError of the spec), raised here
        done += len(finished.done)
        pending = [f for f in pending if f not in finished.done]
        say(f"{what}: {done}/{total} {'chunks' if what == 'robustness' else 'parts'}")
