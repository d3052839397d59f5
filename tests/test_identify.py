"""Identification from relaxation tests: synthetic tests from known laws give their parameters back."""

import json

import numpy as np
import pytest

from hcsynth import identify as idf
from hcsynth.errors import SpecError
from hcsynth.physics.laws import Contact

from conftest import run_cli

TRUTH = {  # the paper's Table 2 means
    "elastic": {"K": 628.92},
    "maxwell": {"b": 349.58, "alpha": 0.27},
    "kelvin_voigt": {"K": 629.11, "b": 112.72},
    "kelvin_boltzmann": {"K": 636.05, "eta": 156.92, "gamma": 0.052},
    "hunt_crossley": {"K": 2000.0, "lambda": 40000.0, "beta": 1.23},
    "qlv": {"K": 2000.0, "eta": 3000.0, "gamma": 0.5, "beta": 1.23},  # instantaneous 3x the relaxed response
}
NOISE = 0.01  # N: a six-axis sensor of the ATI Mini45 class


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    out = {}
    for model, params in TRUTH.items():
        path = tmp_path_factory.mktemp("relax") / f"{model}.csv"
        code, _, err = run_cli("relaxation-test", "--tissue", model, *[f"{k}={v}" for k, v in params.items()],
                               "--noise", NOISE, "--seed", 3, "-o", path)
        assert code == 0, err
        out[model] = path
    return out


@pytest.mark.parametrize("model", list(TRUTH))
def test_synthetic_test_gives_back_its_parameters_and_its_model_wins(model, synthetic):
    data, fits = idf.identify(synthetic[model], "all")
    mine = next(f for f in fits if f.model == model)
    for k, v in TRUTH[model].items():  # the goal: within 1 % at 0.01 N noise on the paper's protocol
        assert mine.parameters[k] == pytest.approx(v, rel=0.01), (k, mine.parameters)
        # one seed: within 4 standard errors (coverage over seeds: tests/test_identify_truth.py)
        assert abs(mine.parameters[k] - v) < 4 * mine.standard_errors[k], (k, mine.standard_errors)
    assert all(v > 0 for f in fits for v in f.parameters.values())
    assert mine.mfe_n == pytest.approx(NOISE * np.sqrt(2 / np.pi), rel=0.1)  # only the noise is left
    assert mine.n_eff > 0.8 * len(mine.abs_error)  # white noise: nearly every sample counts
    assert not mine.degenerate
    # lowest error: nested laws (elastic inside Kelvin-Voigt, Kelvin-Boltzmann and HC, Kelvin-Boltzmann
    # inside qlv) can tie it, never beat it by more than the noise allows; the BIC selects the generating
    # law, except Maxwell, which no spec can be designed on (the extra parameters of qlv buy <1 % of the noise)
    assert mine.mfe_n <= min(f.mfe_n for f in fits) * 1.01
    assert idf.selected(fits).model == (model if model != "maxwell" else idf.selected(fits).model)
    assert idf.selected(fits).model != "maxwell"


def test_the_ramp_is_the_papers_protocol():
    t, x = idf.relaxation_protocol(Contact("hunt_crossley", TRUTH["hunt_crossley"]))
    x0 = (0.5 / 2000.0) ** (1 / 1.23)
    assert x[0] == pytest.approx(x0) and np.max(x) == pytest.approx(x0 + 0.015)
    assert np.sum(x >= x0 + 0.015 - 1e-12) * 1e-3 == pytest.approx(20.0, abs=0.002)
    assert t[1] - t[0] == pytest.approx(1e-3)


def test_exact_lag_integration_matches_a_tight_ode_solution():
    from scipy.integrate import solve_ivp

    t = np.linspace(0, 2, 201)
    x = 0.01 * np.minimum(t, 0.5) / 0.5
    F = idf.simulate_lag(t, x, 0.0, 636.05, 156.92, 0.052)
    xd = lambda s: 0.02 if s < 0.5 else 0.0  # noqa: E731
    sol = solve_ivp(lambda s, f: [(636.05 * np.interp(s, t, x) + 156.92 * xd(s) - f[0]) / 0.052], (0, 2), [0.0],
                    t_eval=t, rtol=1e-10, atol=1e-12, max_step=1e-3)
    assert np.allclose(F, sol.y[0], atol=1e-5)
    uneven = np.sort(np.concatenate([t, t[:-1] + 0.003]))
    Fu = idf.simulate_lag(uneven, np.interp(uneven, t, x), 0.0, 636.05, 156.92, 0.052)
    assert np.allclose(np.interp(t, uneven, Fu), F, atol=1e-9)


def test_offset_before_contact_is_estimated_and_removed(tmp_path):
    t, x, F = idf.synthetic_test(Contact("kelvin_voigt", TRUTH["kelvin_voigt"]), noise_std=0.005, seed=1)
    pre = 200
    t2 = np.concatenate([np.arange(pre) * 1e-3, t + pre * 1e-3])
    x2 = np.concatenate([np.zeros(pre), x])
    F2 = np.concatenate([0.02 + 0.005 * np.random.default_rng(0).standard_normal(pre), F + 0.02])
    path = tmp_path / "offset.csv"
    path.write_text(idf.csv_text(t2, x2, F2))
    data, fits = idf.identify(path, "kelvin_voigt")
    assert fits[0].offset_n == pytest.approx(0.02, abs=0.002)
    assert fits[0].parameters["K"] == pytest.approx(629.11, rel=0.01)


def test_uneven_sampling_is_allowed(tmp_path):
    t, x, F = idf.synthetic_test(Contact("hunt_crossley", TRUTH["hunt_crossley"]), noise_std=0.01, seed=2)
    keep = np.sort(np.random.default_rng(1).choice(len(t), len(t) // 2, replace=False))
    path = tmp_path / "uneven.csv"
    path.write_text(idf.csv_text(t[keep], x[keep], F[keep]))
    _, fits = idf.identify(path, "hunt_crossley")
    assert fits[0].parameters["beta"] == pytest.approx(1.23, rel=0.02)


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


BAD = {
    "missing-column.csv": ("t,x\n" + "".join(f"{i},0.1\n" for i in range(60)), "header"),
    "non-numeric.csv": ("t,x,F\n" + "".join(f"{i},0.1,1\n" for i in range(30)) + "30,abc,1\n", "line 32"),
    "nan.csv": ("t,x,F\n" + "".join(f"{i},0.1,1\n" for i in range(30)) + "30,0.1,nan\n", "line 32"),
    "time-backwards.csv": ("t,x,F\n" + "".join(f"{i},0.1,1\n" for i in range(50)) + "3,0.1,1\n", "line 52"),
    "too-short.csv": ("t,x,F\n" + "".join(f"{i},0.1,1\n" for i in range(10)), "<samples>"),
    "no-contact.csv": ("t,x,F\n" + "".join(f"{i},0,0.01\n" for i in range(60)), "x"),
    "empty.csv": ("", "<file>"),
    "ragged.csv": ("t,x,F\n" + "".join(f"{i},0.1,1\n" for i in range(50)) + "50,0.1\n", "line 52"),
}


@pytest.mark.parametrize("name", list(BAD))
def test_bad_data_exits_2_with_what_and_where(name, tmp_path):
    text, where = BAD[name]
    path = tmp_path / name
    path.write_text(text)
    code, out, err = run_cli("identify", path, "--model", "all")
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and name in err and where in err and "Traceback" not in err


def test_relaxation_test_refuses_bad_tissue_arguments(tmp_path):
    code, _, err = run_cli("relaxation-test", "--tissue", "hunt_crossley", "K=2000", "lambda=4e4", "-o",
                           tmp_path / "x.csv")
    assert code == 2 and "beta" in err
    code, _, err = run_cli("relaxation-test", "--tissue", "jelly", "K=1", "-o", tmp_path / "x.csv")
    assert code == 2 and "jelly" in err
    assert not (tmp_path / "x.csv").exists()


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
