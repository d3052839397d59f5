"""hcsynth/robust/cluster.py: robustness on Dask, and every way a cluster can fail, in one line."""

import numpy as np
import os
import pytest
import signal
import socket
import threading
import time

import hcsynth
from hcsynth.robust.run import robustness

from conftest import EXAMPLES, run_cli


ROBUST = EXAMPLES / "robust-hc-p5.yaml"


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _listener(mode: str):
    """A loopback TCP listener that accepts and then never answers ("silent") or answers with
    garbage; (port, stop)."""
    srv = socket.socket()
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    srv.settimeout(0.2)
    stop = threading.Event()
    conns = []

    def serve():
        deadline = time.monotonic() + 60
        while not stop.is_set() and time.monotonic() < deadline:
            try:
                c, _ = srv.accept()
            except OSError:
                continue
            conns.append(c)
            if mode == "garbage":
                c.sendall(bytes(range(256)) * 16)
        for c in conns:
            c.close()
        srv.close()

    threading.Thread(target=serve, daemon=True).start()
    return srv.getsockname()[1], stop.set


def test_a_dask_cluster_gives_the_same_result_even_when_a_worker_is_killed():
    """A real LocalCluster on loopback: 2 workers, one killed (SIGKILL) mid-run; Dask retries its
    chunks and the per-sample result is identical to the in-process run."""
    from dask.distributed import Client, LocalCluster

    from hcsynth.robust.chunk import chunks, least_chunk

    spec = hcsynth.load_spec(ROBUST)
    n = 3 * least_chunk(spec, "c")  # three chunks: one killed with its worker and retried
    assert len(chunks(n, 2, least_chunk(spec, "c"))) == 3
    local = robustness(spec, samples=n, engine="c")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0") as cluster, Client(cluster) as client:
        pids = list(client.run(os.getpid).values())
        box = {}
        t = threading.Thread(target=lambda: box.update(res=robustness(spec, samples=n, engine="c",
                                                                        scheduler=cluster.scheduler_address)))
        t.start()
        time.sleep(1.5)
        os.kill(pids[0], signal.SIGKILL)
        t.join(timeout=120)
        assert not t.is_alive()
    remote = box["res"]
    for k, v in local.per_sample.items():
        assert np.array_equal(v, remote.per_sample[k], equal_nan=v.dtype.kind == "f"), k
    assert remote.summary["workers"] >= 1


def test_an_unreachable_scheduler_exits_2_within_10_seconds():
    t0 = time.monotonic()
    code, out, err = run_cli("robustness", ROBUST, "--samples", "4", "--scheduler", f"tcp://127.0.0.1:{_free_port()}")
    assert time.monotonic() - t0 < 10
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--scheduler" in err, err


@pytest.mark.parametrize("mode", ["silent", "garbage"])
def test_a_scheduler_that_never_answers_or_answers_garbage_ends_in_one_line(mode):
    """Issue 28: a listener that accepts but never answers hung for good; one answering garbage
    ended in an ArrayMemoryError traceback of '3.07 EiB'."""
    from hcsynth.robust.cluster import ANSWER_TIMEOUT_S

    port, stop = _listener(mode)
    try:
        t0 = time.monotonic()
        code, out, err = run_cli("robustness", ROBUST, "--samples", "4", "--scheduler", f"tcp://127.0.0.1:{port}")
        assert time.monotonic() - t0 < ANSWER_TIMEOUT_S + 8
        assert code == 2 and len(err.strip().splitlines()) == 1 and "--scheduler" in err, err
    finally:
        stop()


@pytest.mark.parametrize("address", ["tls://127.0.0.1:8786", "ucx://127.0.0.1:8786", "inproc://x", "127.0.0.1:8786"])
def test_a_transport_other_than_tcp_is_refused_in_one_line(address):
    code, out, err = run_cli("robustness", ROBUST, "--samples", "4", "--scheduler", address)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "tcp://" in err, err


def test_a_scheduler_without_workers_ends_in_one_line():
    from dask.distributed import LocalCluster

    from hcsynth.robust.cluster import WORKERS_TIMEOUT_S

    with LocalCluster(n_workers=0, processes=True, host="127.0.0.1", dashboard_address="127.0.0.1:0") as cluster:
        t0 = time.monotonic()
        code, out, err = run_cli("robustness", ROBUST, "--samples", "4", "--scheduler", cluster.scheduler_address)
        assert time.monotonic() - t0 < WORKERS_TIMEOUT_S + 10
    assert code == 2 and len(err.strip().splitlines()) == 1 and "no worker" in err, err


def test_a_run_whose_only_worker_leaves_ends_in_one_line(monkeypatch):
    """Issue 28: the only worker stopped mid-run ended in a traceback or a wait for good; now in one
    line: Dask's cancellation of the chunks (their input died with the worker), or, when no chunk
    finishes for STALL_TIMEOUT_S (here 4 s), a SpecError naming the workers left."""
    import subprocess
    import sys

    from dask.distributed import LocalCluster

    from hcsynth.robust import cluster as cl

    monkeypatch.setattr(cl, "STALL_TIMEOUT_S", 4)
    spec = hcsynth.load_spec(ROBUST)
    with LocalCluster(n_workers=0, processes=True, host="127.0.0.1", dashboard_address="127.0.0.1:0") as cluster:
        # one worker without a nanny (nothing restarts it), on loopback
        worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", cluster.scheduler_address,
                                   "--no-nanny", "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard"],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            box = {}

            def run():
                try:
                    robustness(spec, samples=8000, engine="numpy", scheduler=cluster.scheduler_address)
                except hcsynth.SpecError as e:
                    box["error"] = str(e)

            t = threading.Thread(target=run)
            t.start()
            deadline = time.monotonic() + 30
            while not cluster.scheduler.workers and time.monotonic() < deadline:
                time.sleep(0.2)
            time.sleep(2.0)
            worker.kill()  # the only worker stops mid-run
            t.join(timeout=60)
            assert not t.is_alive()
        finally:
            worker.kill()
            worker.wait(timeout=10)
    err = box.get("error", "")  # Dask cancels the chunks whose input died with the worker, or none finishes
    assert ("cancelled" in err or "no chunk finished in 4 s (0 workers left)" in err) and "\n" not in err, box


def test_the_analysis_asked_travels_to_the_workers():
    """--analysis linear on a LocalCluster of two workers: the same per-sample results as in
    this process (no closed loop run there either)."""
    from hcsynth import load_spec
    from hcsynth.robust.run import robustness

    spec = load_spec(ROBUST)
    here = robustness(spec, samples=48, engine="c", analysis="linear").per_sample
    there = robustness(spec, samples=48, engine="c", analysis="linear", workers=2).per_sample
    for k, v in here.items():
        assert np.array_equal(v, there[k], equal_nan=v.dtype.kind == "f"), k
    assert np.all(np.isnan(there["mfe_n"]))


def test_a_task_longer_than_the_stall_timeout_on_live_workers_is_waited_for_within_a_bound(monkeypatch):
    """A tune search is one task of minutes: with its workers up, a task running past
    STALL_TIMEOUT_S (here 1 s) is waited for, up to LONG_TASK_STALLS such periods (then one line)."""
    from dask.distributed import LocalCluster

    from hcsynth.robust import cluster as cl

    monkeypatch.setattr(cl, "STALL_TIMEOUT_S", 1)
    monkeypatch.setattr(cl, "LONG_TASK_STALLS", 2)
    said = []
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0") as cluster:
        out, n = cl.map_on_cluster(lambda shared, t: (time.sleep(t), shared + t)[1], 1.0, [(1.6,)], 0,
                                   cluster.scheduler_address, said.append, "long", "tune")
        assert out == [2.6] and n == 1
        assert any("a task running for over 1 s on 1 workers" in m for m in said), said
        with pytest.raises(hcsynth.SpecError, match=r"no chunk finished in 2 s \(1 workers left\)"):
            cl.map_on_cluster(lambda shared, t: time.sleep(t), 0.0, [(3.0,)], 0, cluster.scheduler_address,
                              said.append, "stuck", "tune")
