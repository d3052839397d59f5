"""`hcsynth design`, end to end: text, JSON, plots and warnings."""

from __future__ import annotations

import json
import pytest
import yaml

from conftest import EXAMPLES, run_cli, make_design, spec_dict
from helpers import one_line_exit_2, spec_file


DESIGN_KEYS = {"order", "linearization", "A", "B", "C", "Phi", "Gamma", "L", "Lr", "kalman_gain", "margins",
               "closed_loop_poles"}


PAPER = yaml.safe_load((EXAMPLES / "paper-hc-p5.yaml").read_text())


def test_design_json_carries_the_documented_keys():
    code, out, err = run_cli("design", EXAMPLES / "paper-hc-p5.yaml", "--json")
    assert code == 0, err
    d = json.loads(out)
    assert DESIGN_KEYS <= set(d)
    assert d["order"] == 2
    assert set(d["linearization"]) == {"x_s", "K_tilde", "lambda_tilde", "offset", "x_s_m", "K_tilde_n_per_m",
                                       "lambda_tilde_n_s_per_m", "offset_n", "lag_s"}
    x_s = (5.0 / 2000.0) ** (1 / 1.23)  # eq. 9 of the paper's tissue
    assert d["linearization"]["x_s_m"] == pytest.approx(x_s, rel=1e-12) == d["linearization"]["x_s"]
    assert set(d["margins"]) == {"gain_margin_db", "phase_margin_deg", "gain_crossover_rad_s",
                                 "phase_crossover_rad_s", "gain_margin_low_db", "gain_margin_low_rad_s",
                                 "gain_interval", "delay_margin_s", "delay_margin_samples", "delay_margin_rad_s",
                                 "modulus_margin", "modulus_margin_rad_s", "gain_crossovers_rad_s",
                                 "phase_crossovers_rad_s", "stable", "spectral_radius", "stable_gain_intervals",
                                 "delay_margin_int_samples", "delay_margin_int_is_lower_bound", "disk"}
    m = d["margins"]
    assert m["stable"] and m["spectral_radius"] < 1 and m["delay_margin_int_samples"] == 4
    assert m["gain_interval"][0] < 1 < m["gain_interval"][1]
    assert m["delay_margin_samples"] == pytest.approx(m["delay_margin_s"] / 0.001)
    assert m["gain_crossover_rad_s"] in m["gain_crossovers_rad_s"]
    assert len(d["kalman_gain"]) == 3 and len(d["L"]) == 1 and len(d["L"][0]) == 2
    assert all(len(p) == 2 for p in d["closed_loop_poles"])
    assert d["closed_loop_poles_rad_s"] == d["closed_loop_poles"] and d["sample_time_s"] == 0.001
    assert d["requested_poles_rad_s"] == [[-5.0, 0.0], [-5.0, 0.0]]


def test_design_json_of_a_linear_model_has_its_linearization_too():
    code, out, _ = run_cli("design", EXAMPLES / "paper-kb-p5.yaml", "--json")
    d = json.loads(out)
    assert code == 0 and d["order"] == 3
    lin = d["linearization"]  # Kelvin-Boltzmann: x_s = F/K, K_tilde = K, lambda_tilde = eta, the lag gamma
    assert lin["x_s_m"] == pytest.approx(5.0 / 636.05, rel=1e-12) and lin["K_tilde_n_per_m"] == pytest.approx(636.05)
    assert lin["lambda_tilde_n_s_per_m"] == pytest.approx(156.92) and lin["lag_s"] == 0.052


def test_design_plot_is_a_png(tmp_path):
    png = tmp_path / "bode.png"
    code, out, err = run_cli("design", EXAMPLES / "paper-kb-p5.yaml", "--plot", png)
    assert code == 0, err
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10000
    assert "margins" in out


def test_human_output_is_a_readable_summary():
    code, out, _ = run_cli("simulate", EXAMPLES / "paper-hc-p5.yaml")
    assert code == 0
    for word in ("rise time", "overshoot", "MFE", "STD"):
        assert word in out


def test_unwise_designs_pass_with_a_clear_warning(tmp_path):
    import yaml

    d = spec_dict()
    d["design"] = {"poles": [-900.0, -900.0]}  # faster than a tenth of the 1 kHz sample rate
    spec = tmp_path / "fast.yaml"
    spec.write_text(yaml.safe_dump(d))
    code, out, err = run_cli("design", spec)
    assert code == 0
    assert "warning" in err and "faster than a tenth of the sample rate" in err
    code, _, err = run_cli("generate", EXAMPLES / "paper-hc-p5.yaml", "-o", tmp_path / "g")
    assert code == 0 and "warning" not in err  # the example has limits and healthy margins
    code, _, err = run_cli("generate", spec, "-o", tmp_path / "g2")
    assert code == 0 and "no limits.u_max" in err


def test_low_margins_warn():
    from hcsynth.cli.report import warnings_for

    d = make_design("kelvin_boltzmann", [-20.0, -20.0, -100.0])
    texts = warnings_for(d)
    assert d.margins.gain_margin_db < 10 and d.margins.phase_margin_deg < 30
    assert any("gain margin" in t and "under 10 dB" in t for t in texts)
    assert any("phase margin" in t and "under 30 deg" in t for t in texts)
    assert warnings_for(make_design("hunt_crossley")) == []


def test_design_prints_the_disk_margin_and_its_skew_on_request():
    import json

    from conftest import EXAMPLES, run_cli

    code, out, err = run_cli("design", EXAMPLES / "paper-hc-p5.yaml", "--json", "--disk-skew", "1")
    m = json.loads(out)["margins"]
    assert code == 0 and m["disk"]["sigma"] == 1.0 and m["disk"]["alpha"] == pytest.approx(m["modulus_margin"], rel=1e-9)
    assert set(m["disk"]) == {"alpha", "sigma", "gain", "phase_deg", "rad_s"}
    code, out, err = run_cli("design", EXAMPLES / "paper-hc-p5.yaml")
    assert "disk margin alpha = " in out and "(skew 0)" in out
    code, _, err = run_cli("design", EXAMPLES / "paper-hc-p5.yaml", "--disk-skew", "1.5")
    assert code == 2 and "--disk-skew" in err


def test_a_force_limit_at_the_operating_force_warns():
    from hcsynth.cli.report import warnings_for

    from conftest import make_design

    d = make_design(limits={"u_max": 50.0, "force_max": 5.0})
    assert any("at or below the operating force" in w for w in warnings_for(d))


def test_unwise_specs_pass_with_a_warning(tmp_path):
    slow = {**PAPER, "design": {"poles": [-1e-4, -1e-4]}}
    code, _, err = run_cli("design", spec_file(tmp_path, slow, "slow.yaml"))
    assert code == 0 and "slower than 1e-3 rad/s" in err
    never = {**PAPER, "design": {"poles": [-1e-300, -1e-300]}}  # z = 1 exactly: refused, not warned
    one_line_exit_2(["design", spec_file(tmp_path, never, "never.yaml")], "design.poles")
    big = {**PAPER, "observer": {**PAPER["observer"], "gain": "time_varying", "P0": 1e300}}
    code, _, err = run_cli("design", spec_file(tmp_path, big, "p0.yaml"))
    assert code == 0 and "observer.P0 = 1e+300" in err
