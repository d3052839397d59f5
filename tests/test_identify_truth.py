"""Identification that tells the truth about real tissue (issue 13): contact from the force,
phases from the protocol, degenerate fits never selected, forces the test covered,
uncertainties that account for correlated residuals, units checked, populations.

The measured tests (docs/data.md) are found by conftest.zwick_dir: under CI a missing
folder fails, elsewhere the tests that need it say so and skip.
"""

import json

import numpy as np
import pytest
import yaml

from hcsynth import identify as idf
from hcsynth.identify.data import relaxation
from hcsynth.physics.laws import Contact

from conftest import run_cli, zwick_dir

def zwick(name: str | None = None):
    base = zwick_dir()
    return base / name if name else sorted(base.glob("*.csv"))


def zwick_like(x_start=0.0, approach=0.0, dt=0.1):
    """A Zwick-like protocol: at rest 0.4 s, 1 mm/s for 6 mm (after ``approach`` in air), hold to 17 s."""
    ramp = (0.006 + approach) / 0.001
    t = np.arange(0.0, 0.4 + ramp + 10.6, dt)
    x = np.interp(t, [0.0, 0.4, 0.4 + ramp, t[-1]], [x_start, x_start, x_start + 0.006 + approach,
                                                     x_start + 0.006 + approach])
    return t, x


def law_force(model, p, t, x, surface=0.0):
    d = np.maximum(x - surface, 0.0)
    return idf.reconstruct(model, p, t, d, np.gradient(d, t), 0.0 if model in ("kelvin_boltzmann", "qlv") else None)


HC = {"K": 3e4, "lambda": 2e5, "beta": 2.1}


def test_phases_come_from_the_protocol_in_the_data():
    t, x = zwick_like()
    data = relaxation(t, x, law_force("hunt_crossley", HC, t, x) + 0.015)
    ramp, hold, unload = (data.phases[k] for k in ("ramp", "hold", "unload"))
    assert t[hold[0]] == pytest.approx(6.4, abs=0.05)  # the indenter stops at 0.4 + 6 s
    assert hold[1] == len(t) and unload[0] == unload[1]  # the test ends in the hold
    d = relaxation(*idf.relaxation_protocol(Contact("hunt_crossley", {"K": 2000.0, "lambda": 4e4, "beta": 1.23})),
                   np.ones(21601))
    assert d.t[d.phases["hold"][0]] == pytest.approx(0.6, abs=0.01)  # the paper's: 0.1 s rest, 0.5 s ramp
    assert d.t[d.phases["unload"][0]] == pytest.approx(20.6, abs=0.01)  # within 0.5 % of the depth
    # measured: the hold begins where the machine stops moving
    m = idf.load_csv(zwick("RDG2_1A.csv"))
    still = np.nonzero(np.abs(np.diff(m.x)) < 1e-6)[0]
    first_still = still[still > m.start][0]
    assert abs(m.phases["hold"][0] - first_still) <= 2


def test_contact_is_found_from_the_force_and_an_approach_in_air_does_not_bias_beta(tmp_path):
    t, x = zwick_like(approach=0.001)
    F = law_force("hunt_crossley", HC, t, x, surface=0.001) + 0.015
    F = F + 0.002 * np.random.default_rng(4).standard_normal(len(t))
    data = relaxation(t, x, F)
    true_contact = 0.4 + 1.0  # 1 mm of air at 1 mm/s
    assert data.contact_time_s >= true_contact - 0.05  # never in the air
    f = idf.fit(data, "hunt_crossley")
    assert f.surface_m == pytest.approx(0.001, abs=3e-4)
    assert f.parameters["beta"] == pytest.approx(HC["beta"], rel=0.03)
    # the same tissue without the approach gives the same law
    t2, x2 = zwick_like()
    F2 = law_force("hunt_crossley", HC, t2, x2) + 0.015 + 0.002 * np.random.default_rng(4).standard_normal(len(t2))
    g = idf.fit(relaxation(t2, x2, F2), "hunt_crossley")
    assert f.parameters["beta"] == pytest.approx(g.parameters["beta"], rel=0.03)
    path = tmp_path / "approach.csv"
    path.write_text(idf.csv_text(t, x, F))
    code, out, err = run_cli("identify", path, "--model", "hunt_crossley", "--json")
    rep = json.loads(out)
    assert rep["data"]["contact_time_s"] >= true_contact - 0.05 and "surface_m" in rep["fits"][0]


def test_kelvin_boltzmann_starts_from_rest_before_contact():
    """Noise free, from the surface at rest: the law's own parameters come back exactly (starting
    relaxed at the first contact sample biased them by percents)."""
    p = {"K": 60.0, "eta": 600.0, "gamma": 3.0}
    t, x = zwick_like()
    data = relaxation(t, x, law_force("kelvin_boltzmann", p, t, x) + 0.0156)
    f = idf.fit(data, "kelvin_boltzmann")
    for k, v in p.items():
        assert f.parameters[k] == pytest.approx(v, rel=1e-4), k


@pytest.mark.parametrize("model,p", [("hunt_crossley", HC), ("qlv", {"K": 4.4e4, "eta": 2.8e5, "gamma": 1.9,
                                                                     "beta": 2.26})])
def test_intervals_cover_the_truth_with_correlated_noise(model, p):
    """AR(1) noise (rho 0.8) on a preloaded Zwick-like test, 40 seeds: the 95 % intervals
    inflated by n / n_eff cover the truth most of the time; without the inflation they would not."""
    t, x = zwick_like(x_start=0.001)
    F0 = idf.reconstruct(model, p, t, x, np.gradient(x, t), None)
    seeds = 40
    cover = {k: 0 for k in p}
    naive = {k: 0 for k in p}
    for seed in range(seeds):
        w = np.random.default_rng(seed).standard_normal(len(t))
        e = np.empty(len(t))
        e[0] = w[0]
        for i in range(1, len(t)):
            e[i] = 0.8 * e[i - 1] + 0.6 * w[i]
        f = idf.fit(relaxation(t, x, F0 + 0.005 * e), model)
        assert f.n_eff < 0.35 * len(f.abs_error)  # the correlation is seen (white noise: ~n)
        shrink = np.sqrt(f.n_eff / len(f.abs_error))
        for k, v in p.items():
            lo, hi = f.ci95[k]
            cover[k] += lo < v < hi
            half = np.log(hi / lo) / 2 * shrink
            mid = np.log(f.parameters[k])
            naive[k] += abs(np.log(v) - mid) < half
    for k in p:
        assert cover[k] >= 0.75 * seeds, (k, cover)
        assert naive[k] <= cover[k] - 0.2 * seeds, (k, naive, cover)


def test_real_data_kelvin_boltzmann_at_its_bound_is_reported_and_never_selected(tmp_path):
    spec = tmp_path / "s.yaml"
    code, out, err = run_cli("identify", zwick("RDG2_1A.csv"), "--model", "all", "--json", "--emit-spec", spec)
    assert code == 0, err
    rep = json.loads(out)
    kb = next(f for f in rep["fits"] if f["model"] == "kelvin_boltzmann")
    assert kb["degenerate"] and "K" in kb["at_bound"] and "degenerate" in kb["not_selectable"]
    sel = next(f for f in rep["fits"] if f["model"] == rep["selected_model"])
    assert not sel["degenerate"] and rep["selected_model"] != "maxwell"
    emitted = yaml.safe_load(spec.read_text())
    assert emitted["contact"]["model"] == rep["selected_model"]
    assert f"wrote {spec}: {rep['selected_model']}" in err
    code, out, err = run_cli("design", spec, "--json")
    assert code == 0, err
    assert json.loads(out)["linearization"]["x_s_m"] <= rep["data"]["indentation_max_m"]


def test_design_refuses_an_equilibrium_far_outside_anything_measured(tmp_path):
    from conftest import spec_dict

    kb = {"model": "kelvin_boltzmann", "K": 4e-6, "eta": 2333.0, "gamma": 17.85}  # the degenerate fit
    d = spec_dict(contact=kb, design={"poles": [-5.0, -5.0, -25.0]})
    p = tmp_path / "far.yaml"
    p.write_text(yaml.safe_dump(d))
    code, _, err = run_cli("design", p)
    assert code == 2 and "operating_point.force" in err and "half a metre" in err
    d = spec_dict(contact={"model": "hunt_crossley", "K": 2000.0, "lambda": 4e4, "beta": 1.23},
                  operating_point={"force": 5.0, "indentation_max": 0.005})  # x_s = 7.66 mm
    p.write_text(yaml.safe_dump(d))
    code, _, err = run_cli("design", p)
    assert code == 2 and "operating_point.indentation_max" in err and "7.665 mm" in err


def test_emitted_force_lies_in_the_test_and_extrapolation_is_refused(tmp_path):
    spec = tmp_path / "s.yaml"
    code, out, err = run_cli("identify", zwick("RDG1_4.csv"), "--model", "all", "--json", "--emit-spec", spec)
    assert code == 0, err
    rep = json.loads(out)
    emitted = yaml.safe_load(spec.read_text())
    assert emitted["operating_point"]["force"] < rep["data"]["force_max_n"]
    assert emitted["operating_point"]["indentation_max"] >= rep["data"]["indentation_max_m"]
    out2 = tmp_path / "five.yaml"
    code, _, err = run_cli("identify", zwick("RDG1_4.csv"), "--model", "all", "--emit-spec", out2, "--force", 5)
    assert code == 2 and "--force" in err and "measured indentation" in err and not out2.exists()
    code, _, err = run_cli("identify", zwick("RDG1_4.csv"), "--model", "maxwell", "--emit-spec", out2)
    assert code == 2 and "maxwell" in err and not out2.exists()


def test_data_in_millimetres_or_millinewtons_is_warned(tmp_path):
    m = np.loadtxt(zwick("RDG15A.csv"), delimiter=",", skiprows=1)
    mm = tmp_path / "mm.csv"
    mm.write_text(idf.csv_text(m[:, 0], m[:, 1] * 1e3, m[:, 2]))
    code, _, err = run_cli("identify", mm, "--model", "elastic")
    assert code == 0 and "warning" in err and "mm" in err
    mn = tmp_path / "mn.csv"
    mn.write_text(idf.csv_text(m[:, 0], m[:, 1], m[:, 2] * 1e4))
    code, _, err = run_cli("identify", mn, "--model", "elastic")
    assert code == 0 and "warning" in err and "newtons" in err
    code, _, err = run_cli("identify", zwick("RDG15A.csv"), "--model", "elastic")
    assert code == 0 and "warning" not in err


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


@pytest.mark.parametrize("case,field", [("x_huge", "x"), ("F_huge", "F"), ("t_subnormal", "t"), ("x_tiny", "x")])
def test_values_no_test_reaches_are_refused_in_one_line(case, field, tmp_path):
    t, x = zwick_like()
    F = law_force("hunt_crossley", HC, t, x) + 0.015
    t, x, F = {"x_huge": (t, x * 1e306, F), "F_huge": (t, x, F * 1e306), "t_subnormal": (t * 1e-310, x, F),
               "x_tiny": (t, x * 1e-300, F)}[case]
    p = tmp_path / f"{case}.csv"
    p.write_text("t,x,F\n" + "".join(f"{a!r},{b!r},{c!r}\n" for a, b, c in zip(map(float, t), map(float, x),
                                                                                 map(float, F))))
    code, out, err = run_cli("identify", p, "--model", "all")
    assert code == 2 and len(err.strip().splitlines()) == 1 and f": {field}: " in err and "Traceback" not in err
