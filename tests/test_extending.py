"""docs/extending.md's four recipes, each followed by a toy in tests/extending/: a contact law
in one file plus an example spec, a distribution in one file, a margin in one file, a backend
in its own folder plus one registration line. Each toy is checked against an independent
computation, and the command line runs them all through $HCSYNTH_EXTENSIONS.

In-process tests register the toys through the ``extended`` fixture, which restores every
registry afterwards: other tests in the same worker see the built-in tool only."""

from __future__ import annotations

import contextlib
import importlib
import json
import math
import numpy as np
import os
import pytest
import subprocess
import sys

from conftest import ROOT


EXT = ROOT / "tests" / "extending"


TOYS = ("toy_law", "toy_distribution", "toy_margin", "toy_backend")


SPEC = EXT / "stiffening.yaml"


@contextlib.contextmanager
def _toys():
    """The four toys registered; every registry restored afterwards."""
    from hcsynth import backends, distributions
    from hcsynth.control import margins
    from hcsynth.physics import laws

    saved = [(laws._REGISTRY, dict(laws._REGISTRY)), (laws._PARAMETERS, dict(laws._PARAMETERS)),
             (distributions._REGISTRY, dict(distributions._REGISTRY)), (margins._FIGURES, dict(margins._FIGURES)),
             (backends._TARGETS, dict(backends._TARGETS))]
    sys.path.insert(0, str(EXT))
    try:
        yield {name: importlib.import_module(name) for name in TOYS}
    finally:
        sys.path.remove(str(EXT))
        for name in TOYS:
            sys.modules.pop(name, None)
        for reg, before in saved:
            reg.clear()
            reg.update(before)


@pytest.fixture
def extended():
    with _toys() as toys:
        yield toys


def _cli(*args, env_extra=None, timeout=300):
    env = {**os.environ, "PYTHONPATH": str(EXT), "HCSYNTH_EXTENSIONS": ",".join(TOYS), **(env_extra or {})}
    return subprocess.run([sys.executable, str(ROOT / "cli.py"), *map(str, args)], capture_output=True, text=True,
                          env=env, cwd=ROOT, timeout=timeout)


def test_the_toys_register_and_afterwards_nothing_of_them_is_left():
    from hcsynth import backends, distributions
    from hcsynth.control.margins import FIGURES
    from hcsynth.physics.laws import LAWS, MODEL_PARAMETERS

    with _toys():
        assert "stiffening_kelvin_voigt" in LAWS and "triangular" in distributions.FAMILIES
        assert "c_single" in backends.TARGETS and "gain_margin_next_sample_db" in FIGURES
    assert "stiffening_kelvin_voigt" not in LAWS and "stiffening_kelvin_voigt" not in MODEL_PARAMETERS
    assert "triangular" not in distributions.FAMILIES and "c_single" not in backends.TARGETS
    assert "gain_margin_next_sample_db" not in FIGURES


def test_a_law_in_one_file_designs_at_its_closed_form_equilibrium(extended):
    """The toy law's linearization equals the closed form: x_s the real root of
    K x + k3 x^3 = F, K_tilde = K + 3 k3 x_s^2, lambda_tilde = b; the design meets the contract
    (placed poles, unit static gain) like any built-in law."""
    from hcsynth import design, load_spec

    d = design(load_spec(SPEC))
    K, k3, b = 600.0, 2.0e6, 100.0
    roots = np.roots([k3, 0.0, K, -5.0])
    x_s = float(roots[np.argmin(np.abs(roots.imag))].real)
    lin = d.linearization
    assert lin.x_s == pytest.approx(x_s, rel=1e-12)
    assert lin.K_tilde == pytest.approx(K + 3.0 * k3 * x_s**2, rel=1e-12)
    assert lin.lambda_tilde == pytest.approx(b, rel=1e-12)
    assert d.margins.stable


def test_a_law_without_an_enclosure_is_certified_inconclusive_never_proved(extended):
    """certify proves only laws that enclose their linearization (Law.enclosure): the toy law
    has none, so its box is searched (corners and centre, all stable) and left inconclusive,
    naming why, with all of its volume unproved."""
    from hcsynth import certify, design, load_spec

    c = certify(design(load_spec(SPEC)))
    assert c.verdict == "inconclusive" and c.unproved_fraction == 1.0
    assert all("no linearization enclosure" in m["theorem"] for m in c.method)


def test_a_law_in_one_file_is_offered_by_init_schema_and_identification(extended, tmp_path):
    from hcsynth import design, load_spec
    from hcsynth.identify import fit, models, relaxation, synthetic_test
    from hcsynth.init import starting_spec
    from hcsynth.physics.laws import Contact
    from hcsynth.schema import schema

    p = tmp_path / "init.yaml"
    p.write_text(starting_spec("stiffening_kelvin_voigt", "toy_init"))
    assert design(load_spec(p)).margins.stable  # init's spec designs as written
    forms = json.dumps(schema())
    assert '"stiffening_kelvin_voigt"' in forms and '"triangular"' in forms
    assert "stiffening_kelvin_voigt" in models()
    truth = Contact("stiffening_kelvin_voigt", {"K": 600.0, "k3": 2.0e6, "b": 100.0})
    t, x, F = synthetic_test(truth, noise_std=0.005, seed=1)
    got = fit(relaxation(t, x, F), "stiffening_kelvin_voigt").parameters
    for k, v in truth.params.items():
        assert got[k] == pytest.approx(v, rel=0.02), k


def test_a_distribution_in_one_file_draws_its_law_and_is_checked_by_the_spec(extended, tmp_path):
    """The triangular draws follow scipy's triang(c = 1/2) (Kolmogorov-Smirnov) within
    [low, high]; the spec refuses high <= low, naming the field."""
    from scipy.stats import kstest, triang

    from hcsynth import load_spec
    from hcsynth.errors import SpecError
    from hcsynth.robust.sampling import draw_samples

    spec = load_spec(SPEC)
    s = draw_samples(spec.uncertainty, np.arange(20000))
    k = s.tissue["K"]
    assert 450.0 <= k.min() and k.max() <= 750.0
    assert kstest(k, triang(0.5, loc=450.0, scale=300.0).cdf).pvalue > 1e-3
    assert kstest(s.gain, triang(0.5, loc=0.7, scale=0.6).cdf).pvalue > 1e-3
    assert abs(float(np.mean(s.final)) - 6.0) < 0.05  # its mean, the middle
    bad = tmp_path / "bad.yaml"
    bad.write_text(SPEC.read_text().replace("K: {dist: triangular, low: 450.0, high: 750.0}",
                                            "K: {dist: triangular, low: 750.0, high: 450.0}"))
    with pytest.raises(SpecError, match=r"uncertainty\.tissue\.K\.high.*a number > low"):
        load_spec(bad)


def test_a_margin_in_one_file_is_what_python_control_says(extended):
    """The toy margin (gain margin with one more sample of delay) against python-control's
    closed loop poles of k z^-1 L(z): stable just below its gain, unstable just above."""
    import control

    from hcsynth import design, load_spec

    d = design(load_spec(SPEC))
    gm = d.margins.extra["gain_margin_next_sample_db"]
    assert math.isfinite(gm) and gm > 0
    L = d.to_control().loop
    z1 = control.tf([1.0], [1.0, 0.0], d.sample_time)

    def radius(k):
        return float(np.max(np.abs(control.poles(control.feedback(k * z1 * L, 1)))))

    k = 10.0 ** (gm / 20.0)
    assert radius(k * (1.0 - 1e-4)) < 1.0 < radius(k * (1.0 + 1e-4))


def test_a_backend_in_its_own_folder_equals_the_reference_and_regenerates_identically(extended, tmp_path):
    from hcsynth import backends, design, load_spec, lower
    from hcsynth.check import check
    from hcsynth.verify import verify

    d = design(load_spec(SPEC))
    results = verify(d, ("c_single",))
    assert results and all(r.ok and r.max_abs_diff == 0.0 for r in results)
    model = lower(d)
    files = backends.render(model, "c_single")
    assert list(files) == ["toy_stiff_single.h"]
    assert backends.render(model, "c_single") == files  # byte-identical on regeneration
    backends.write(files, str(tmp_path / "out"))
    findings, _ = check(str(tmp_path / "out"), str(SPEC))
    assert findings and all(f.ok for f in findings)


def test_the_command_line_runs_every_toy_through_hcsynth_extensions(tmp_path):
    """design (the margin in text and JSON), robustness (percentiles of the toy margin over
    toy-distributed draws of the toy law, the C engine), generate and verify with the toy
    backend, init and schema: all through $HCSYNTH_EXTENSIONS in a fresh process."""
    p = _cli("design", SPEC, "--json")
    assert p.returncode == 0, p.stderr
    mg = json.loads(p.stdout)["margins"]
    assert mg["gain_margin_next_sample_db"] > 0
    text = _cli("design", SPEC)
    assert "GM with one more sample of delay = " in text.stdout
    r = _cli("robustness", SPEC, "--json", "--quiet", "--samples", "60", "--csv", tmp_path / "r.csv")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    st = summary["metrics"]["gain_margin_next_sample_db"]
    assert st["count"] > 0 and st["min"] <= st["p50"] <= st["max"]
    assert "gain_margin_next_sample_db" in (tmp_path / "r.csv").read_text().splitlines()[0].split(",")
    w = _cli("robustness", SPEC, "--json", "--quiet", "--samples", "60", "--worst-by", "gain_margin_next_sample_db",
             "--require", "gain_margin_next_sample_db.min>0")
    assert w.returncode == 0, w.stderr
    far = _cli("robustness", SPEC, "--quiet", "--samples", "60", "--require", "gain_margin_next_sample_db.min>1000")
    assert far.returncode == 1 and "gain_margin_next_sample_db.min" in far.stderr, far.stderr
    worst = json.loads(w.stdout)["worst"]["metrics"]["gain_margin_next_sample_db"]
    assert worst == pytest.approx(st["min"], rel=1e-12)
    g = _cli("generate", SPEC, "--target", "c_single", "-o", tmp_path / "gen")
    assert g.returncode == 0, g.stderr
    assert sorted(os.listdir(tmp_path / "gen")) == ["toy_stiff_single.h"]
    v = _cli("verify", SPEC, "--target", "c_single", "--json")
    assert v.returncode == 0, v.stderr
    i = _cli("init", "--model", "stiffening_kelvin_voigt")
    assert i.returncode == 0 and "model: stiffening_kelvin_voigt" in i.stdout


def test_a_broken_extension_is_one_line_and_exit_2(tmp_path):
    (tmp_path / "broken_ext.py").write_text("raise RuntimeError('no')\n")
    for names, want in (("broken_ext", "broken_ext: RuntimeError: no"), ("no_such_module", "ModuleNotFoundError"),
                        ("os;rm -rf", "comma-separated Python module names"),
                        ("toy_law,toy_law2", "ModuleNotFoundError")):
        p = subprocess.run([sys.executable, str(ROOT / "cli.py"), "design", str(SPEC)], capture_output=True, text=True,
                           env={**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{EXT}",
                                "HCSYNTH_EXTENSIONS": names}, timeout=120)
        assert p.returncode == 2, (names, p.stderr)
        assert p.stderr.count("\n") == 1 and want in p.stderr and "Traceback" not in p.stderr, p.stderr


def test_registering_a_name_twice_or_an_incomplete_fact_is_refused(extended):
    from hcsynth.backends import register
    from hcsynth.control.margins import Figure, register_margin
    from hcsynth.distributions import register_distribution
    from hcsynth.physics.laws import LAWS, Law, register_law

    with pytest.raises(ValueError):
        register_law(LAWS["stiffening_kelvin_voigt"])
    with pytest.raises(ValueError, match="unit and a kind"):
        Law("half", ("K",), lambda p, x, xd, de="beta": p["K"] * x, units={}, kinds={}, description="")
    with pytest.raises(ValueError):
        register_distribution(extended["toy_distribution"].TRIANGULAR)
    with pytest.raises(ValueError, match="ends with its unit"):
        register_margin(Figure("next", "dB", "x", "x", lambda r: np.zeros(len(r.loops))))
    with pytest.raises(ValueError):
        register_margin(Figure("phase_margin_deg", "deg", "x", "x", lambda r: np.zeros(len(r.loops))))
    with pytest.raises(TypeError):
        register(object())
