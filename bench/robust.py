"""Robustness engine throughput: samples per second of the C engine against the numpy batch
on the same samples (one process), and the closed loops on 1 and 2 Dask workers (the paper's
HC p = 5 design, 6 s at 1 kHz, Table 2 spreads, no linear analysis)."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from hcsynth import load_spec
from hcsynth.robust.chunk import chunks, least_chunk, run_chunk


def paper_spec(root, samples: int):
    """examples/robust-hc-p5.yaml reduced to the paper's case: Table 2 tissues, the ideal robot,
    5 N (the benchmark's closed loops)."""
    spec = load_spec(root / "examples" / "robust-hc-p5.yaml")
    from hcsynth.spec import Dist

    unc = dataclasses.replace(spec.uncertainty, gain=Dist("fixed", 1.0), delay_samples=Dist("fixed", 0.0),
                              final=Dist("fixed", 5.0), samples=samples)
    return dataclasses.replace(spec, uncertainty=unc)


CLUSTER_REPEATS = 3  # the closed loops on a cluster: the median of this many runs on the same cluster


def _loops(spec, samples, engine, workers, starts=None, tasks=None, repeats=CLUSTER_REPEATS):
    """Seconds for ``samples`` closed loops, in this process or on a LocalCluster of ``workers``
    started before the clock (its start, and the first contact that loads the engine on every
    worker, appended to ``starts``; on a cluster the median of ``repeats`` runs)."""
    from hcsynth.robust.cluster import run_on_cluster

    if not workers:
        t0 = time.perf_counter()
        for a, b in chunks(samples, 1):
            run_chunk(spec, a, b, engine, linear=False)
        return time.perf_counter() - t0
    import logging

    from dask.distributed import LocalCluster

    t0 = time.perf_counter()
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0", silence_logs=logging.CRITICAL) as cluster:
        addr = cluster.scheduler_address
        warm = 2 * least_chunk(spec, engine, "simulation") * workers  # two chunks a worker: each loads its engine
        run_on_cluster(spec, warm, 0, addr, engine, lambda _m: None, linear=False)
        if starts is not None:
            starts.append(time.perf_counter() - t0)
        runs = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            run_on_cluster(spec, samples, 0, addr, engine, lambda _m: None, linear=False)
            runs.append(time.perf_counter() - t0)
        elapsed = float(np.median(runs))
        if tasks is not None:  # Dask's own cost of a task on this cluster: empty tasks, timed alike
            tasks.append(_empty_task_s(addr))
        return elapsed


PROTOTYPE_REPEATS = 3


def _against_prototype(spec, samples: int, progress) -> dict:
    """The engine against bench/prototype.py (its baseline) on the same drawn tissues, timed in
    turns (best of PROTOTYPE_REPEATS each): the engine as a robustness run calls it (chunks of
    the run: drawing, validity, the loops), the prototype on the tissues and rests alone."""
    from hcsynth.control.design import design
    from hcsynth.physics.equilibrium import equilibria
    from hcsynth.robust.sampling import draw_samples

    from .prototype import Prototype

    progress(f"robust: the engine against the lane-wise prototype, {samples} loops")
    d = design(spec)
    drawn = draw_samples(spec.uncertainty, np.arange(samples), "beta")
    K, lam, beta = (drawn.tissue[k] for k in ("K", "lambda", "beta"))
    x0 = equilibria("hunt_crossley", {"K": K, "lambda": lam, "beta": beta}, spec.simulation.reference.initial)
    from hcsynth.robust.engine import FLAGS

    proto = Prototype(d)  # as described: -O3 -march=native
    wide = Prototype(d, extra_flags=tuple(f for f in FLAGS if f.startswith("-mprefer-vector-width")))  # the engine's vectors
    steps = int(round(spec.simulation.duration / spec.sample_time))
    t_p, t_w, t_e = [], [], []
    for _ in range(PROTOTYPE_REPEATS):
        for p, store in ((proto, t_p), (wide, t_w)):
            t0 = time.perf_counter()
            mfe = p.run(K, lam, beta, x0, drawn.final, steps)
            store.append(time.perf_counter() - t0)
        t_e.append(_loops(spec, samples, "c", 0))
    engine = run_chunk(spec, 0, min(samples, 512), "c", linear=False)["mfe_n"]
    per = 1e9 / samples / steps
    return {"prototype_ns_per_loop_step": min(t_p) * per, "engine_ns_per_loop_step": min(t_e) * per,
            "prototype_engine_vectors_ns_per_loop_step": min(t_w) * per,
            "ratio_engine_to_prototype": min(t_e) / min(t_p),
            "ratio_engine_to_prototype_engine_vectors": min(t_e) / min(t_w),
            "max_abs_mfe_diff_engine_prototype_n": float(np.max(np.abs(engine - mfe[:len(engine)])))}


EMPTY_TASKS = 400


def _empty_task_s(address: str) -> float:
    """Seconds a task costs on the cluster at ``address`` when it does nothing: EMPTY_TASKS of
    them submitted and gathered, the elapsed time times the workers over their number."""
    from dask.distributed import Client

    with Client(address) as client:
        n = len(client.scheduler_info()["workers"])
        client.gather(client.map(abs, range(8), pure=False))  # warm (abs: a task that does nothing)
        t0 = time.perf_counter()
        client.gather(client.map(abs, range(EMPTY_TASKS), pure=False))
        return (time.perf_counter() - t0) * n / EMPTY_TASKS


def run(root, samples: int = 8192, scaling_samples: int = 65536, million: bool = False, progress=print) -> dict:
    spec = paper_spec(root, samples)
    run_chunk(spec, 0, 8, "c", linear=False)  # compile the engine once
    progress(f"robust: {samples} closed loops on the C engine and on the numpy batch")
    t_c = _loops(spec, samples, "c", 0)
    t_np = _loops(spec, samples, "numpy", 0)
    a = run_chunk(spec, 0, 256, "c", linear=False)
    b = run_chunk(spec, 0, 256, "numpy", linear=False)
    agree = float(np.nanmax(np.abs(a["mfe_n"] - b["mfe_n"])))
    out = {"samples": samples, "c_samples_per_s": samples / t_c, "numpy_samples_per_s": samples / t_np,
           "ratio_c_to_numpy": t_np / t_c, "c_ns_per_loop_step": t_c / samples / 6000 * 1e9,
           "max_abs_mfe_diff_c_numpy_n": agree}
    out.update(_against_prototype(spec, samples, progress))
    if not scaling_samples:  # the tiny run: no cluster
        return out
    spec = paper_spec(root, scaling_samples)
    progress(f"robust: {scaling_samples} closed loops on 1 and 2 Dask workers")
    starts: list = []
    empty: list = []
    t1 = _loops(spec, scaling_samples, "c", 1, starts)
    t2 = _loops(spec, scaling_samples, "c", 2, starts, empty)
    n_tasks = len(chunks(scaling_samples, 2, least_chunk(spec, "c", "simulation")))  # as run_on_cluster cuts them
    task_s = 2 * t2 / n_tasks  # a chunk's time on its worker
    out.update({"scaling_samples": scaling_samples, "one_worker_s": t1, "two_workers_s": t2,
                "tasks_two_workers": n_tasks, "task_s": task_s, "empty_task_s": empty[0],
                "task_overhead_fraction": empty[0] / task_s,
                "cluster_start_s": starts,  # 1 and 2 workers: outside the timed region
                "scaling_efficiency": t1 / (2 * t2),
                "projected_million_two_workers_s": t2 * 1e6 / scaling_samples})
    if million:
        progress("robust: 1,000,000 closed loops on 2 Dask workers")
        spec = paper_spec(root, 1_000_000)
        out["million_two_workers_s"] = _loops(spec, 1_000_000, "c", 2, repeats=1)  # the cluster's start not counted
    return out


def _linear_time(spec, samples: int, repeats: int) -> tuple[float, float, int]:
    """(seconds a sample of the linear analysis of ``samples`` draws of ``spec``'s box, seconds a
    matrix of numpy's batched eigenvalues of as many random matrices of the median sample's
    closed-loop size, that size), timed in turns."""
    from hcsynth import design
    from hcsynth.analysis.true_loop import linear_analysis
    from hcsynth.robust.sampling import draw_samples

    d = design(spec)
    s = draw_samples(spec.uncertainty, np.arange(samples), "beta")
    linear_analysis(d, draw_samples(spec.uncertainty, np.arange(8), "beta"))  # warm
    size = d.loop().closed_loop_matrix(1.0).shape[0] + int(np.median(s.delay_samples))  # the median sample's loop
    mats = np.random.default_rng(0).standard_normal((samples, size, size))
    t_lin, t_eig = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        linear_analysis(d, s)
        t_lin.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        np.linalg.eigvals(mats)
        t_eig.append(time.perf_counter() - t0)
    return float(np.median(t_lin)) / samples, float(np.median(t_eig)) / samples, size


def linear(root, samples: int = 2000, repeats: int = 3, progress=print) -> dict:
    """The linear analysis per sample (verdict and every margin) against numpy's batched
    eigenvalues of as many matrices of the closed loop's size (the baseline the issue measures
    against), side by side: robust-hc-p5's full box (tissues, gains, delays 0-5, set-points), and
    the paper's case (Table 2 tissues, the ideal robot, 5 N: the million closed loops' own)."""
    progress(f"robust: the linear analysis of {samples} drawn loops (robust-hc-p5's box and the paper's case)")
    lin, eig, size = _linear_time(load_spec(root / "examples" / "robust-hc-p5.yaml"), samples, repeats)
    p_lin, p_eig, p_size = _linear_time(paper_spec(root, samples), samples, repeats)
    return {"samples": samples, "closed_loop_size": size, "linear_us_per_sample": lin * 1e6,
            "eigvals_us_per_matrix": eig * 1e6, "ratio_linear_to_eigvals": lin / eig,
            "paper_closed_loop_size": p_size, "paper_linear_us_per_sample": p_lin * 1e6,
            "paper_eigvals_us_per_matrix": p_eig * 1e6, "paper_ratio_linear_to_eigvals": p_lin / p_eig}


def tuning(root, budget: int = 24, samples: int = 200, progress=print) -> dict:
    """hcsynth tune on robust-hc-p5 (p_unstable <= 0 and phase_margin_deg.p5 >= 35 over its full
    box): wall time, candidates a second, and how far the search got within the budget."""
    from hcsynth import tune
    from hcsynth.tuning.search import STAGES

    spec = load_spec(root / "examples" / "robust-hc-p5.yaml")
    progress(f"tune: robust-hc-p5, budget {budget}, {samples} draws a candidate")
    t0 = time.perf_counter()
    res = tune(spec, require=["p_unstable<=0", "phase_margin_deg.p5>=35"], budget=budget, starts=3,
               samples=samples, fresh_samples=4 * samples, seed=0)
    seconds = time.perf_counter() - t0
    stages = {s: sum(c.stage == s for c in res.trace) for s in STAGES}
    return {"budget": budget, "samples": samples, "seconds": seconds, "candidates_per_s": len(res.trace) / seconds,
            "stages": stages, "found": res.spec is not None,
            "objective": None if res.best is None else res.best.objective,
            "closest_violation": None if res.closest is None else res.closest.violation}
