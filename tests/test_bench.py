"""bench/: the benchmarks run on a tiny setting and write their results."""

import json
import subprocess
import sys

from conftest import ROOT


def test_bench_runs_on_a_tiny_setting_and_writes_its_results(tmp_path):
    p = subprocess.run([sys.executable, "-m", "bench", "--tiny", "--quiet", "--out", str(tmp_path)], cwd=ROOT,
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    res = json.loads((tmp_path / "results.json").read_text())
    assert len(res["latency"]) == 8
    for v in res["latency"].values():
        assert v["hcsynth_ns"] > 0 and v["casadi_ns"] > 0 and v["dense_loop_ns"] > 0
        assert v["footprint"]["host"]["data"] == 0 and v["footprint"]["host"]["bss"] == 0
        assert v["operations"]["mul"] > 0
        assert (v["arithmetic_alone_ns"] > 0) if v["gain"] == "steady_state" else v["arithmetic_alone_ns"] is None
        assert (v["direct_form_ns"] > 0) if v["gain"] == "steady_state" else v["direct_form_ns"] is None
        assert v["no_slp"]["hcsynth_ns"] > 0 and v["no_slp"]["casadi_ns_first_samples"] > 0  # gcc builds it again
        assert v["arithmetic_alone_ns_first_samples"] > 0
    assert res["synthesis"]["heavy_modules_loaded_by_generate"] == []
    t = res["throughput"]
    assert t["max_abs_force_diff_vs_reference_n"] < 1e-9
    assert t["max_rel_metric_diff_vs_reference"] < 1e-9
    assert t["naive_max_abs_mfe_diff_vs_reference_n"] < 1e-9
    assert t["engine_max_rel_metric_diff_vs_reference"] < 1e-9 and t["engine_sims_per_s"] > 0  # the fast path too
    text = (tmp_path / "RESULTS.md").read_text()
    for heading in ("Step latency", "Footprint", "Synthesis time", "Simulation throughput", "Robustness engine",
                    "Linear analysis"):
        assert heading in text
    rb = res["robustness"]
    assert rb["max_abs_mfe_diff_c_numpy_n"] < 1e-9 and rb["c_samples_per_s"] > 0 and rb["numpy_samples_per_s"] > 0
    # the engine's baseline computes the same closed loops (its own C, from the paper design's matrices)
    assert rb["max_abs_mfe_diff_engine_prototype_n"] < 1e-9 and rb["prototype_ns_per_loop_step"] > 0
    la = res["linear_analysis"]
    assert la["linear_us_per_sample"] > 0 and la["eigvals_us_per_matrix"] > 0 and la["closed_loop_size"] >= 5
    assert la["paper_linear_us_per_sample"] > 0 and la["paper_closed_loop_size"] == 5  # 2 plant + 3 observer states


def test_the_arithmetic_alone_is_the_generated_steps_own_arithmetic(tmp_path):
    """bench's floor under the step (its arithmetic alone) computes the generated step's commands
    bit for bit on a closed loop that never saturates nor faults; a time-varying gain's on its path
    before the fixed point (eq. 35 every sample), the first 500 samples (the gain not yet frozen)."""
    import numpy as np

    from bench.latency import arithmetic_step, config_design
    from hcsynth import backends, lower, simulate

    for example, gain, count in (("paper-hc-p5", "steady_state", 3000), ("paper-kb-p5", "steady_state", 3000),
                                 ("paper-hc-p5", "time_varying", 500), ("paper-kb-p5", "time_varying", 500)):
        d = config_design(example, "double", gain)
        name = d.spec.name
        files = backends.render(lower(d, "double"), "c", spec_file=f"{example}.yaml")
        for fname, text in files.items():
            (tmp_path / fname).write_text(text)
        arith = arithmetic_step(name, files[f"{name}.c"], tmp_path)
        tr = simulate(d, precision="double")
        y, r = tr.y[:count], tr.r[:count]
        assert np.max(np.abs(tr.u[:count])) < d.spec.limits.u_max  # nothing saturates
        drv = tmp_path / f"{name}_drv.c"
        drv.write_text(f'#include <stdio.h>\n#include "{name}.h"\n'
                       f"double {arith}({name}_state *s, double y, double r);\n"
                       "static const double Y[] = {" + ", ".join(repr(float(v)) for v in y) + "};\n"
                       "static const double R[] = {" + ", ".join(repr(float(v)) for v in r) + "};\n"
                       f"int main(void) {{ {name}_state a, b; int k; {name}_init(&a, Y[0]); {name}_init(&b, Y[0]);\n"
                       f"  for (k = 0; k < {len(y)}; ++k) {{ double u = {name}_step(&a, Y[k], R[k]), v = {arith}(&b, Y[k], R[k]);\n"
                       '    printf("%a %a\\n", u, v); }\n'
                       f"  return {name}_faults(&a) != 0u; }}\n")
        exe = tmp_path / f"{name}_drv"
        subprocess.run(["gcc", "-std=c99", "-O2", str(drv), str(tmp_path / f"{name}.c"), str(tmp_path / f"{arith}.c"),
                        "-o", str(exe), "-lm"], check=True, capture_output=True, text=True)
        out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split("\n")
        pairs = [line.split() for line in out if line]
        assert len(pairs) == len(y) and all(a == b for a, b in pairs), example


def test_the_direct_form_is_the_same_controller(tmp_path):
    """bench's direct form of the steady-state step (another operation order of the same affine map)
    gives the generated step's commands to rounding (1e-9 of the command's scale) on a closed loop
    that never saturates nor faults: a comparison of two orders of one controller, not of two."""
    import numpy as np

    from bench.latency import config_design, direct_step
    from hcsynth import simulate

    for example in ("paper-hc-p5", "paper-kb-p5"):
        d = config_design(example, "double", "steady_state")
        direct = direct_step(d, "double", tmp_path)
        tr = simulate(d, precision="double")
        y, r, u = tr.y[:3000], tr.r[:3000], tr.u[:3000]
        drv = tmp_path / f"{direct}_drv.c"
        drv.write_text(f'#include <stdio.h>\n#include "{direct}.h"\n'
                       "static const double Y[] = {" + ", ".join(repr(float(v)) for v in y) + "};\n"
                       "static const double R[] = {" + ", ".join(repr(float(v)) for v in r) + "};\n"
                       f"int main(void) {{ {direct}_state s; int k; {direct}_init(&s, Y[0]);\n"
                       f'  for (k = 0; k < {len(y)}; ++k) printf("%.17g\\n", {direct}_step(&s, Y[k], R[k]));\n'
                       "  return 0; }\n")
        exe = tmp_path / f"{direct}_drv"
        subprocess.run(["gcc", "-std=c99", "-O2", str(drv), str(tmp_path / f"{direct}.c"), "-o", str(exe)], check=True,
                       capture_output=True, text=True)
        got = np.array(subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split(), dtype=float)
        assert np.max(np.abs(tr.u[:3000])) < d.spec.limits.u_max
        assert np.max(np.abs(got - u)) <= 1e-9 * np.max(np.abs(u)), example
