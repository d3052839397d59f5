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
    assert res["synthesis"]["heavy_modules_loaded_by_generate"] == []
    t = res["throughput"]
    assert t["max_abs_force_diff_vs_reference_n"] < 1e-9
    assert t["max_rel_metric_diff_vs_reference"] < 1e-9
    assert t["naive_max_abs_mfe_diff_vs_reference_n"] < 1e-9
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
