"""hcsynth/identify/report.py: identify's text, JSON and emitted spec."""

import json
import pytest
import yaml


from conftest import run_cli
from helpers import law_force, zwick, zwick_like


HC = {"K": 3e4, "lambda": 2e5, "beta": 2.1}


def test_json_keys_and_emitted_spec_designs_and_simulates(synthetic, tmp_path):
    spec = tmp_path / "tissue.yaml"
    code, out, err = run_cli("identify", synthetic["hunt_crossley"], "--model", "all", "--json",
                             "--emit-spec", spec, "--plot", tmp_path / "fit.png")
    assert code == 0, err
    rep = json.loads(out)
    assert {"fits", "kruskal_wallis"} <= set(rep)
    for f in rep["fits"]:
        assert {"model", "parameters", "offset_n", "mfe_n", "std_n", "phases", "standard_errors", "ci95",
                "n_eff", "degenerate", "at_bound"} <= set(f)
        assert set(f["phases"]) == {"ramp", "hold", "unload"}
    assert rep["kruskal_wallis"]["whole"]["all"] < 0.05
    assert set(rep["kruskal_wallis"]["ramp"]["against_hunt_crossley"]) == {"elastic", "kelvin_voigt",
                                                                             "kelvin_boltzmann", "qlv"}
    assert rep["hcsynth_version"] and rep["format_version"] >= 3
    phases = rep["data"]["phases"]  # the paper's protocol: 0.6 s to the hold, 20 s hold, 1 s back
    assert phases["hold"]["stop_s"] - phases["hold"]["start_s"] == pytest.approx(20.0, abs=0.01)
    assert phases["unload"]["stop_s"] - phases["unload"]["start_s"] == pytest.approx(1.0, abs=0.01)
    code, out, err = run_cli("identify", synthetic["kelvin_boltzmann"], "--model", "kelvin_boltzmann", "--json")
    one = json.loads(out)
    assert [f["model"] for f in one["fits"]] == ["kelvin_boltzmann"] and one["model"] == "kelvin_boltzmann"
    assert one["parameters"] == one["fits"][0]["parameters"]
    assert set(one["fits"][0]["parameters"]) == {"K", "eta", "gamma"}
    code, out, err = run_cli("design", spec, "--json")
    assert code == 0, err
    assert json.loads(out)["model"] == "hunt_crossley"
    code, out, err = run_cli("simulate", spec, "--json")
    assert code == 0 and abs(json.loads(out)["final_error_n"]) < 0.05
    assert (tmp_path / "fit.png").read_bytes()[:4] == b"\x89PNG"


def test_emitting_a_maxwell_spec_is_refused(synthetic, tmp_path):
    code, _, err = run_cli("identify", synthetic["maxwell"], "--model", "maxwell", "--emit-spec", tmp_path / "m.yaml")
    assert code == 2 and "maxwell" in err and not (tmp_path / "m.yaml").exists()


def test_the_emitted_spec_takes_r_from_the_measured_noise_and_prints_plain_numbers(tmp_path):
    """Issue 21: --emit-spec copied the paper's R = 0.005 N^2 whatever the data's noise, and wrote
    numbers such as 1.2000000000000002. R is now the variance of the noise measured before contact
    (a measured test: 0.21-0.7 mN rms), said in a comment; the numbers carry at most 6 significant
    digits."""
    import re

    import yaml

    from conftest import zwick_dir
    from hcsynth import identify as idf

    data_path = str(zwick_dir() / "FF1_1A.csv")
    spec = tmp_path / "s.yaml"
    code, _, err = run_cli("identify", data_path, "--model", "qlv", "--emit-spec", spec, "--force", "1.2")
    assert code == 0, err
    text = spec.read_text()
    R = yaml.safe_load(text)["observer"]["R"]
    noise = idf.identify(data_path, "elastic")[0].noise_std
    assert 1e-4 < noise < 2e-3 and R == pytest.approx(noise ** 2, rel=1e-3)
    assert "observer.R = " in text and "variance of the force noise measured before contact" in text
    assert not re.search(r"\d\.\d{10,}", text), text  # no 1.2000000000000002
    assert yaml.safe_load(text)["operating_point"]["force"] == 1.2
    code, _, err = run_cli("design", spec)
    assert code == 0, err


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
