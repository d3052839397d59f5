"""hcsynth/identify/population.py: a population of measured tissues the robustness analysis reads."""

import json
import yaml

from conftest import run_cli
from helpers import zwick


def test_the_measured_tissue_goals_and_a_population_the_robustness_analysis_reads(tmp_path):
    files = zwick()
    assert len(files) == 17
    pop = tmp_path / "tissues.yaml"
    code, out, err = run_cli("identify", *files, "--model", "all", "--json", "--population", pop)
    assert code == 0, err
    rep = json.loads(out)
    ratios = []
    for t in rep["tests"]:
        by = {f["model"]: f for f in t["fits"]}
        ratios.append(by["qlv"]["mfe_n"] / min(by["hunt_crossley"]["mfe_n"], by["kelvin_boltzmann"]["mfe_n"]))
        assert not by[t["selected_model"]]["degenerate"]  # no degenerate fit selected
    assert sum(r <= 0.7 for r in ratios) >= 15, ratios  # the goal
    kb = [next(f for f in t["fits"] if f["model"] == "kelvin_boltzmann") for t in rep["tests"]]
    assert sum(f["degenerate"] for f in kb) == 8 and all(f["at_bound"] == ["K"] for f in kb if f["degenerate"])
    summary = rep["summary"]
    assert summary["qlv"]["selected_count"] + sum(v["selected_count"] for k, v in summary.items() if k != "qlv") == 17
    entries = yaml.safe_load(pop.read_text())
    law = max(summary, key=lambda m: summary[m]["selected_count"])
    assert {e["contact"]["model"] for e in entries} == {law}
    assert all(e["source"].endswith(".csv") and e["mfe_n"] > 0 for e in entries)
    # the population drives a robustness run
    from conftest import spec_dict

    d = spec_dict(contact=dict(entries[0]["contact"]), design={"poles": [-5.0, -5.0, -25.0]},
                  operating_point={"force": 0.3},
                  simulation={"tissue": dict(entries[0]["contact"]), "duration": 2.0,
                              "reference": {"initial": 0.05, "final": 0.3, "step_time": 0.5}},
                  limits={"u_max": 50.0, "force_max": 2.0},
                  uncertainty={"tissue": {"population": str(pop)}, "samples": 8, "seed": 2})
    sp = tmp_path / "robust.yaml"
    sp.write_text(yaml.safe_dump(d))
    code, out, err = run_cli("robustness", sp, "--json")
    assert code == 0, err
    assert json.loads(out)["samples"] == 8
    code, out, err = run_cli("identify", *files[:3], "--model", "qlv")
    assert code == 0 and "qlv MFE / the better" not in out and files[2].name in out
