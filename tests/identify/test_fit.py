"""hcsynth/identify/fit.py and stats.py: the parameters of each law from a relaxation test, with
intervals that cover the truth."""

import json
import numpy as np
import pytest
import yaml

from hcsynth import identify as idf
from hcsynth.identify.data import relaxation

from conftest import run_cli, TRUTH
from helpers import law_force, zwick, zwick_like


NOISE = 0.01  # N: a six-axis sensor of the ATI Mini45 class


HC = {"K": 3e4, "lambda": 2e5, "beta": 2.1}


@pytest.mark.parametrize("model", list(TRUTH))
def test_synthetic_test_gives_back_its_parameters_and_its_model_wins(model, synthetic):
    data, fits = idf.identify(synthetic[model], "all")
    mine = next(f for f in fits if f.model == model)
    for k, v in TRUTH[model].items():  # the goal: within 1 % at 0.01 N noise on the paper's protocol
        assert mine.parameters[k] == pytest.approx(v, rel=0.01), (k, mine.parameters)
        # one seed: within 4 standard errors (coverage over seeds: tests/identify/test_fit.py)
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
