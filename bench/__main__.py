"""hcsynth's benchmarks, in one go:  python -m bench [--tiny] [--out DIR]

Writes bench/RESULTS.md (tables, with the machine and compiler named) and
bench/results.json. Timing lives here, never in the test suite; the tests run this with
--tiny and check that it runs and that its fast paths give the reference results.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench import latency, robust, throughput  # noqa: E402
from hcsynth import design, load_spec  # noqa: E402

EXAMPLE = ROOT / "examples" / "paper-hc-p5.yaml"


def _million_with_linear(r: dict, la: dict | None) -> str:
    """Issue 25's goal for 10^6 loops counts their linear analysis too: the closed loops' projection
    plus the linear analysis at its measured cost a sample, on the same 2 workers."""
    if not la:
        return ""
    linear = la["paper_linear_us_per_sample"] * 1e-6 * 1e6 / 2
    total = r["projected_million_two_workers_s"] + linear
    text = f"; with their linear analysis (section 6, the paper's case) **{total:.0f} s** projected (goal 30 s"
    if r.get("engine_ns_per_loop_step") and r.get("prototype_engine_vectors_ns_per_loop_step"):
        # what the goal asks of the closed loops: even at the prototype's own speed (no metrics, faults or delay)
        fastest = r["projected_million_two_workers_s"] * r["prototype_engine_vectors_ns_per_loop_step"] \
            / r["engine_ns_per_loop_step"]
        text += (f"; with the closed loops at the wide prototype's own speed, section 5, {fastest + linear:.0f} s: "
                 f"{fastest:.0f} s of loops and {linear:.0f} s of linear analysis")
    return text + ")"


def machine() -> dict:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    gcc = subprocess.run(["gcc", "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    arm = subprocess.run(["arm-none-eabi-gcc", "--version"], capture_output=True, text=True).stdout.splitlines()
    import casadi
    import numpy

    return {"cpu": cpu, "cores": __import__("os").cpu_count(), "system": platform.platform(),
            "python": platform.python_version(), "numpy": numpy.__version__, "casadi": casadi.__version__,
            "gcc": gcc, "arm_gcc": arm[0] if arm else None}


def synthesis(runs: int, work: Path, progress=print) -> dict:
    """Wall time of `hcsynth generate` against a bare import of what it needs, interleaved."""
    gen = [sys.executable, str(ROOT / "cli.py"), "generate", str(EXAMPLE), "-o", str(work / "gen"), "--force"]
    base = [sys.executable, "-c", "import casadi, numpy, jinja2, yaml"]
    tg, tb = [], []
    for k in range(runs):
        progress(f"synthesis: run {k + 1}/{runs}")
        for cmd, store in ((gen, tg), (base, tb)):
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True)
            store.append(time.perf_counter() - t0)
    probe = ("import sys, runpy; sys.argv = ['hcsynth', 'generate', %r, '-o', %r, '--force'];"
             "from hcsynth.cli import main; main(sys.argv[1:]);"
             "print(' '.join(m for m in ('control', 'matplotlib', 'scipy') if m in sys.modules))"
             % (str(EXAMPLE), str(work / "gen")))
    loaded = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=ROOT,
                            env={**__import__("os").environ, "PYTHONPATH": str(ROOT)}).stdout.split()
    g, b = statistics.median(tg), statistics.median(tb)
    return {"generate_s": g, "baseline_import_s": b, "ratio": g / b, "runs": runs,
            "heavy_modules_loaded_by_generate": [m for m in loaded if m in ("control", "matplotlib", "scipy")]}


def markdown(res: dict) -> str:
    m = res["machine"]
    lines = ["# hcsynth benchmarks", "",
             f"Machine: {m['cpu']}, {m['cores']} cores, {m['system']}; Python {m['python']}, numpy {m['numpy']}, "
             f"CasADi {m['casadi']}; host compiler `{m['gcc']}`" + (f"; cross compiler `{m['arm_gcc']}`" if m['arm_gcc']
                                                                  else "") + ".",
             "", "Regenerate with `python -m bench` (about a minute). Medians of repeated runs; the machine is "
                 "shared, so read ratios, not absolute times.", ""]
    lat = res["latency"]
    lines += ["## 1. Step latency (ns per sample, -O2, one program, recorded closed-loop inputs)", "",
              "Each command feeds the next sample's prediction (the loop dependency is real). Each "
              "variant's state sits in turn at the 8 double-aligned offsets of a cache line (the timing "
              "of a few-nanosecond step depends on it by up to ~3 ns); the median is over all of them. CasADi: "
              "`casadi.CodeGenerator` of the identical step built from the same `Design` matrices "
              "(sparsified, so its zeros are folded too); dense: a hand-written C loop over the dense matrices. "
              "hcsynth's step also checks its inputs and result and saturates; the baselines do neither. "
              "Arithmetic alone: the generated step's own `const` lines (its operation order) and the state "
              "stores, without the check, the saturation and the fault bits, in the same driver: what any step "
              "with this arithmetic costs here (steady-state gain here; the time-varying gain's below). Direct "
              "form: the same map as xa' = A xa + b_u u + b_y y, u' = Lr r - (c_x xa + c_u u + c_y y), every sum "
              "a balanced tree, no delta form and no check (`bench/latency.py` `direct_step`): another operation "
              "order for the same step, whose state updates are one product and three sums deep.", "",
              "| controller | precision | gain | hcsynth | CasADi | dense loop | arithmetic alone | direct form "
              "| hcsynth / CasADi | hcsynth / dense | arithmetic alone / CasADi | direct form / CasADi "
              "| mul + add (+ div) |",
              "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for v in lat.values():
        ops = v["operations"]
        arith, direct = v.get("arithmetic_alone_ns"), v.get("direct_form_ns")
        lines.append(f"| {v['example']} | {v['precision']} | {v['gain']} | {v['hcsynth_ns']:.2f} | "
                     f"{v['casadi_ns']:.2f} | {v['dense_loop_ns']:.2f} | "
                     + (f"{arith:.2f}" if arith is not None else "-") + " | "
                     + (f"{direct:.2f}" if direct is not None else "-") + f" | **{v['ratio_hcsynth_to_casadi']:.2f}** | "
                     f"{v['ratio_hcsynth_to_dense']:.2f} | "
                     + (f"{v['ratio_arithmetic_alone_to_casadi']:.2f}" if arith is not None else "-") + " | "
                     + (f"{v['ratio_direct_form_to_casadi']:.2f}" if direct is not None else "-")
                     + f" | {ops['mul']} + {ops['add']}" + (f" + {ops['div']}" if ops["div"] else "") + " |")
    first = next(iter(lat.values()))["first_samples"]
    lines += ["", "Goal: hcsynth's step at most 0.5 x CasADi's on every row, before the fixed point too (issue 25). "
              "Where the arithmetic alone is above 0.5 x, no step with this operation order (the delta form the "
              "Python reference, C, Eigen and the engine share) reaches it in this driver: its state goes through "
              "memory between calls, and each state's update is a product, a balanced sum and the delta form's "
              "add on that path. Where the direct form is above 0.5 x too, reordering the step's arithmetic does "
              "not reach it either (and the direct form gives up what the delta form is for: the small "
              "innovation y - xa0 formed exactly, single precision's accuracy).", "",
              "Time-varying gain: eq. 35 does not depend on the measurements and reaches an exact "
              "floating-point fixed point after 800-3500 samples (1-3.5 s); from then on the generated step "
              "reuses the gain instead of recomputing it, with the same numbers (tested bit for bit). The "
              f"table above is the median over the whole run; over the first {first} samples, before the fixed "
              "point, the step costs (arithmetic alone: its path before the fixed point, eq. 35 every sample):", "",
              "| controller | precision | hcsynth | CasADi | arithmetic alone | hcsynth / CasADi | arithmetic alone / "
              "CasADi |", "|---|---|---:|---:|---:|---:|---:|"]
    for v in lat.values():
        if v["gain"] == "time_varying":
            fa = v.get("arithmetic_alone_ns_first_samples")
            lines.append(f"| {v['example']} | {v['precision']} | {v['hcsynth_ns_first_samples']:.2f} | "
                         f"{v['casadi_ns_first_samples']:.2f} | " + (f"{fa:.2f}" if fa is not None else "-") + " | "
                         f"{v['hcsynth_ns_first_samples'] / v['casadi_ns_first_samples']:.2f} | "
                         + (f"{fa / v['casadi_ns_first_samples']:.2f}" if fa is not None else "-") + " |")
    if all("no_slp" in v for v in lat.values()):
        lines += ["", "The same driver with every variant built again with `-fno-tree-slp-vectorize` (gcc's SLP "
                  "vectorizer, on at -O2 since gcc 12, packs pairs of a step's scalar operations into SSE2 vectors; "
                  "their shuffles can sit on the loop-carried path): what it does to each code, not a build the "
                  "goal is read on (the goal is each code at plain -O2).", "",
                  "| controller | precision | gain | hcsynth | CasADi | hcsynth / CasADi | first samples: hcsynth | "
                  "CasADi | hcsynth / CasADi |", "|---|---|---|---:|---:|---:|---:|---:|---:|"]
        for v in lat.values():
            o = v["no_slp"]
            lines.append(f"| {v['example']} | {v['precision']} | {v['gain']} | {o['hcsynth_ns']:.2f} | "
                         f"{o['casadi_ns']:.2f} | {o['hcsynth_ns'] / o['casadi_ns']:.2f} | "
                         f"{o['hcsynth_ns_first_samples']:.2f} | {o['casadi_ns_first_samples']:.2f} | "
                         f"{o['hcsynth_ns_first_samples'] / o['casadi_ns_first_samples']:.2f} |")
    lines += ["",
              "## 2. Footprint of each generated controller (bytes)", "",
              "| controller | precision | gain | host .text | host .rodata | .data | .bss | Cortex-M4 -Os .text "
              "| Cortex-M4 .rodata | state struct | stack (step, host / M4) |",
              "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for v in lat.values():
        f = v["footprint"]
        h = f["host"]
        m4 = f.get("cortex_m4_Os", {})
        lines.append(f"| {v['example']} | {v['precision']} | {v['gain']} | {h['text']} | {h['rodata']} | "
                     f"{h['data']} | {h['bss']} | {m4.get('text', '-')} | {m4.get('rodata', '-')} | "
                     f"{f['state_bytes']} | {f['stack_bytes_step']} / {f.get('cortex_m4_stack_bytes_step', '-')} |")
    s = res["synthesis"]
    lines += ["", "No mutable data: .data and .bss are 0 (the constants are literals, in .rodata or the "
                  "instruction stream); RAM is the caller's state struct and the stack. Cortex-M4: "
                  "`-mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard -Os`; double controllers there use "
                  "software double arithmetic (the FPU is single precision): choose float for an M4.", "",
              "## 3. Synthesis time", "",
              "| `hcsynth generate` (paper-hc-p5) | `python -c \"import casadi, numpy, jinja2, yaml\"` | ratio |",
              "|---:|---:|---:|",
              f"| {s['generate_s']:.3f} s | {s['baseline_import_s']:.3f} s | **{s['ratio']:.2f}** |", "",
              f"Goal: at most 2 x. Heavy modules loaded by `generate`: "
              f"{', '.join(s['heavy_modules_loaded_by_generate']) or 'none (no python-control, matplotlib or scipy)'}.",
              ""]
    if "cortex_m4_footprint_markdown" in res:
        lines += ["### Every example controller on the Cortex-M4 (float, bytes)", "",
                  "Flash = .text + .rodata + .data; RAM = the state struct + .data + .bss + the step's stack "
                  "(`-fstack-usage`).", "", res["cortex_m4_footprint_markdown"], ""]
    t = res["throughput"]
    lines += ["## 4. Simulation throughput (closed loops of the paper case per second)", "",
              f"{t['batch']} Hunt-Crossley tissues drawn around Table 2's means with its spreads, the paper's "
              f"HC p = 5 controller, {t['duration_s']:g} s ({t['steps']} samples) each.", "",
              "| pure-Python reference loop | naive numpy batch (baseline) | hcsynth batch | hcsynth / naive "
              "| hcsynth / reference | the robustness engine (C) | engine / naive |",
              "|---:|---:|---:|---:|---:|---:|---:|",
              f"| {t['reference_loop_sims_per_s']:.2f} | {t['naive_numpy_batch_sims_per_s']:.0f} | "
              f"{t['hcsynth_batch_sims_per_s']:.0f} | **{t['ratio_hcsynth_to_naive']:.2f}** | "
              f"{t['ratio_hcsynth_to_reference']:.0f} | "
              + (f"{t['engine_sims_per_s']:.0f} | **{t['engine_sims_per_s'] / t['naive_numpy_batch_sims_per_s']:.2f}** |"
                 if "engine_sims_per_s" in t else "- | - |"), "",
              (f"The fast path, the robustness engine (the step printed lane-wise, compiled; built before the clock): "
               f"{t['batch']} simulations in **{t['engine_wall_s']:.2f} s** (goal: 10,000 in under 2 s), max "
               f"relative metric difference against the reference loop {t['engine_max_rel_metric_diff_vs_reference']:.1e} "
               f"(goal: 1e-9; its tissue's powers are the vector library's exp and log). " if "engine_wall_s" in t
               else "No host compiler: no fast path measured. ")
              + f"hcsynth's numpy batch (what runs without a compiler, `--engine numpy`): {t['batch']} simulations in "
              f"**{t['hcsynth_batch_wall_s']:.2f} s**; against the reference loop on tissues {t['checked_tissues']}: "
              f"max |dF| = {t['max_abs_force_diff_vs_reference_n']:.1e} N, max relative metric difference "
              f"{t['max_rel_metric_diff_vs_reference']:.1e} (goal: 1e-9).", ""]
    r = res.get("robustness")
    if r:
        lines += ["## 5. Robustness engine (closed loops of the paper case, Table 2 tissues)", "",
                  "| engine | samples | samples/s | ns per loop-step |", "|---|---:|---:|---:|",
                  f"| C (lane-wise printed controller, CasADi tissue) | {r['samples']} | {r['c_samples_per_s']:.0f} | "
                  f"{r['c_ns_per_loop_step']:.1f} |",
                  f"| numpy batch | {r['samples']} | {r['numpy_samples_per_s']:.0f} | "
                  f"{r['c_ns_per_loop_step'] * r['ratio_c_to_numpy']:.1f} |", "",
                  "Against its baseline, bench/prototype.py (the paper step printed lane-wise over blocks of "
                  "512 tissues, -O3 -march=native, the tissue law as exp(beta log x) in its own -ffast-math "
                  "unit; no fault bits, no delay, one metric), on the same tissues, timed in turns: engine "
                  f"{r['engine_ns_per_loop_step']:.1f} ns per loop-step (as a robustness run calls it: drawing, "
                  f"validity, loops), prototype {r['prototype_ns_per_loop_step']:.1f} ns: "
                  f"**{r['ratio_engine_to_prototype']:.2f} x** (goal 1.5 x). The engine is built with "
                  "-mprefer-vector-width=512 (AVX-512 where the host has it); the prototype built so too: "
                  f"{r['prototype_engine_vectors_ns_per_loop_step']:.1f} ns, "
                  f"{r['ratio_engine_to_prototype_engine_vectors']:.2f} x. Max |dMFE| between them "
                  f"{r['max_abs_mfe_diff_engine_prototype_n']:.1e} N.", "",
                  f"C / numpy: **{r['ratio_c_to_numpy']:.2f} x** (goal 4 x); max |dMFE| = "
                  f"{r['max_abs_mfe_diff_c_numpy_n']:.1e} N (goal 1e-9)."
                  + (f" Dask: {r['scaling_samples']} loops in {r['one_worker_s']:.1f} s on 1 worker, "
                     f"{r['two_workers_s']:.1f} s on 2 (efficiency **{r['scaling_efficiency']:.2f}**, goal 0.85; "
                     f"each cluster started and warmed before the clock: "
                     f"{' and '.join(f'{x:.1f} s' for x in r['cluster_start_s'])}; on 2 workers "
                     f"{r['tasks_two_workers']} tasks of {r['task_s'] * 1e3:.0f} ms, Dask's own cost of a task "
                     f"(empty tasks on the same cluster) {r['empty_task_s'] * 1e3:.2f} ms = "
                     f"**{100 * r['task_overhead_fraction']:.1f} %** of one, goal under 5 %); "
                     f"1,000,000 loops on 2 workers: projected {r['projected_million_two_workers_s']:.0f} s"
                     + (f", measured **{r['million_two_workers_s']:.0f} s**" if "million_two_workers_s" in r else "")
                     + " (goal 60 s)" + _million_with_linear(r, res.get("linear_analysis"))
                     + "." if "scaling_samples" in r else ""), ""]
    la = res.get("linear_analysis")
    if la:
        lines += ["## 6. Linear analysis of drawn loops (verdict and every margin)", "",
                  "| loops | samples | hcsynth, us per sample | numpy eigvals of one closed-loop-size matrix (batched), us | "
                  "ratio |", "|---|---:|---:|---:|---:|",
                  f"| examples/robust-hc-p5.yaml's box | {la['samples']} | {la['linear_us_per_sample']:.1f} | "
                  f"{la['eigvals_us_per_matrix']:.2f} ({la['closed_loop_size']} x {la['closed_loop_size']}) | "
                  f"**{la['ratio_linear_to_eigvals']:.1f}** |"]
        if "paper_linear_us_per_sample" in la:
            lines += [f"| the paper's case (section 5's loops) | {la['samples']} | {la['paper_linear_us_per_sample']:.1f} | "
                      f"{la['paper_eigvals_us_per_matrix']:.2f} ({la['paper_closed_loop_size']} x "
                      f"{la['paper_closed_loop_size']}) | **{la['paper_ratio_linear_to_eigvals']:.1f}** |"]
        from hcsynth.robust.chunk import LINEAR_S, LOOP_STEP_S

        lines += ["", "Goal: at most 10 x. Every sample's verdict and each edge of its gain interval are eigenvalue "
                  "problems of their own (the verdict, and just inside and just outside each edge: up to 5 a stable "
                  "sample): with numpy's eigenvalues those alone were about 5 x; the drawn loops' compiled solver "
                  "(`hcsynth.analysis.eigen`: numpy decides every matrix within 1e-8 of |z| = 1) takes about half of "
                  "numpy's time on these sizes.", "",
                  f"Dask tasks are cut from estimates of these costs (`hcsynth.robust.chunk`): {LINEAR_S * 1e6:.0f} us "
                  f"a sample's linear analysis (measured above: {la['linear_us_per_sample']:.0f}), "
                  f"{LOOP_STEP_S['c'] * 1e9:.0f} ns a closed loop's sample on the C engine (section 5: "
                  + (f"{res['robustness']['engine_ns_per_loop_step']:.1f}" if 'engine_ns_per_loop_step'
                     in res.get('robustness', {}) else "-") + ").", ""]
    tu = res.get("tuning")
    if tu:
        st = tu["stages"]
        lines += ["## 7. Tuning (examples/robust-hc-p5.yaml: p_unstable <= 0 and phase_margin_deg.p5 >= 35 over its box)",
                  "", "| budget | draws a candidate | s | candidates per s | refused | stopped by the linear screen | "
                  "closed loops | found |", "|---:|---:|---:|---:|---:|---:|---:|---|",
                  f"| {tu['budget']} | {tu['samples']} | {tu['seconds']:.1f} | **{tu['candidates_per_s']:.2f}** | "
                  f"{st['refused']} | {st['linear']} | {st['closed loop']} | "
                  + (f"yes: rise_time_s.p95 {tu['objective']:.3g} s" if tu["found"]
                     else f"no (closest violation {tu['closest_violation']:.3g})") + " |", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench", description=__doc__.splitlines()[0])
    p.add_argument("--tiny", action="store_true", help="a few seconds: small batch, few repeats (for the tests)")
    p.add_argument("--out", help="folder for RESULTS.md and results.json (default: bench/, or bench/build/tiny "
                                 "with --tiny, so a tiny run never overwrites the committed results)")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--million", action="store_true", help="also run 1,000,000 closed loops on 2 workers (~2 min)")
    a = p.parse_args(argv)
    say = (lambda _m: None) if a.quiet else (lambda m: print(m, file=sys.stderr, flush=True))
    out = Path(a.out) if a.out else (ROOT / "bench" / "build" / "tiny" if a.tiny else ROOT / "bench")
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="hcsynth-bench-") as tmp:
        work = Path(tmp)
        res = {"machine": machine(), "tiny": a.tiny}
        res["latency"] = latency.run(work / "latency", steps=600 if a.tiny else 60000,
                                     repeats=3 if a.tiny else 24, progress=say)
        res["synthesis"] = synthesis(1 if a.tiny else 7, work, progress=say)
        d = design(load_spec(EXAMPLE))
        res["throughput"] = throughput.run(d, batch=40 if a.tiny else 10000, duration=1.0 if a.tiny else None,
                                           reference_runs=2 if a.tiny else 3, check=4 if a.tiny else 5,
                                           progress=say)
        res["robustness"] = robust.run(ROOT, samples=64 if a.tiny else 8192, scaling_samples=0 if a.tiny else 65536,
                                       million=a.million, progress=say)
        res["linear_analysis"] = robust.linear(ROOT, samples=200 if a.tiny else 2000, repeats=1 if a.tiny else 3,
                                               progress=say)
        res["tuning"] = robust.tuning(ROOT, budget=3 if a.tiny else 24, samples=16 if a.tiny else 200, progress=say)
        if not a.tiny and not __import__("shutil").which("arm-none-eabi-gcc") is None:
            sys.path.insert(0, str(ROOT / "firmware"))
            import run as firmware

            say("footprint: every example on the Cortex-M4")
            paths = sorted((ROOT / "examples").glob("*.yaml"))
            res["cortex_m4_footprint"] = [firmware.footprint(str(p)) for p in paths]
            res["cortex_m4_footprint_markdown"] = firmware.footprint_markdown(paths)
    (out / "results.json").write_text(json.dumps(res, indent=2) + "\n")
    (out / "RESULTS.md").write_text(markdown(res) + "\n")
    say(f"wrote {out / 'RESULTS.md'} and {out / 'results.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
