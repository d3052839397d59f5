"""The command line as a user meets it: JSON keys, exit codes, one-line errors."""

import json
import os
from pathlib import Path

import pytest

from conftest import EXAMPLES, ROOT, run_cli

BAD = Path(__file__).parent / "bad_specs"
BAD_SPECS = sorted(p for p in BAD.iterdir() if p.suffix == ".yaml")
DESIGN_KEYS = {"order", "linearization", "A", "B", "C", "Phi", "Gamma", "L", "Lr", "kalman_gain", "margins",
               "closed_loop_poles"}
SIM_KEYS = {"rise_time_s", "overshoot_n", "mfe_n", "std_n", "peak_n", "final_error_n"}


def expected_field(path: Path) -> str:
    if path.is_dir():
        return "<file>"
    for line in path.read_bytes().decode("latin-1").splitlines():
        if line.startswith("# expect-field:"):
            return line.split(":", 1)[1].strip()
    raise AssertionError(f"{path} names no expected field")


def test_the_corpus_has_at_least_30_bad_specs():
    assert len(BAD_SPECS) >= 30


@pytest.mark.parametrize("path", BAD_SPECS, ids=lambda p: p.stem)
def test_bad_spec_exits_2_with_one_line_naming_file_and_field(path, tmp_path):
    out_csv, out_png = tmp_path / "t.csv", tmp_path / "t.png"
    code, out, err = run_cli("simulate", path, "--csv", out_csv, "--plot", out_png)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert str(path) in lines[0] or path.name in lines[0]
    assert expected_field(path) in lines[0]
    assert out == ""
    assert list(tmp_path.iterdir()) == []  # nothing written, not even a temporary file
    assert not Path("/tmp/hcsynth-pwned").exists()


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


def test_simulate_json_csv_and_plot(tmp_path):
    csv, png = tmp_path / "run.csv", tmp_path / "run.png"
    code, out, err = run_cli("simulate", EXAMPLES / "paper-hc-p5.yaml", "--json", "--csv", csv, "--plot", png)
    assert code == 0, err
    m = json.loads(out)
    assert SIM_KEYS <= set(m) and {"name", "hcsynth_version", "format_version", "safety"} <= set(m)
    rows = csv.read_text().splitlines()
    assert rows[0] == "t,r,F,u,y,p,faults" and len(rows) == 6001  # the contract's columns first
    assert abs(float(rows[-1].split(",")[2]) - 5.0) < 0.05
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10000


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


def test_bad_arguments_are_one_line_and_exit_2():
    code, out, err = run_cli("design")
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    code, out, err = run_cli("frobnicate", "x.yaml")
    assert code == 2 and len(err.strip().splitlines()) == 1


def test_missing_spec_file():
    code, _, err = run_cli("design", "no/such/spec.yaml")
    assert code == 2 and "no/such/spec.yaml" in err and len(err.strip().splitlines()) == 1


def test_unwritable_output_is_one_line(tmp_path):
    code, _, err = run_cli("simulate", EXAMPLES / "paper-hc-p5.yaml", "--csv", tmp_path / "nope" / "x.csv")
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_version_and_module_entry_point():
    import subprocess
    import sys

    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.run([sys.executable, "-m", "hcsynth", "--version"], capture_output=True, text=True, env=env)
    assert p.returncode == 0 and p.stdout.startswith("hcsynth ")


def test_installed_console_script_generates_with_its_packaged_templates(tmp_path):
    """The wheel ships templates/: the console script works outside the checkout."""
    import shutil
    import subprocess
    import sys

    exe = shutil.which("hcsynth", path=os.path.dirname(sys.executable))
    assert exe, "hcsynth is not installed in this environment: run `bash .ci/setup` (the README's test command does)"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "HCSYNTH_TEMPLATES")}
    spec = tmp_path / "hc.yaml"
    spec.write_text((EXAMPLES / "paper-hc-p5.yaml").read_text())
    p = subprocess.run([exe, "generate", str(spec), "-o", str(tmp_path / "out"), "--target", "eigen"],
                       capture_output=True, text=True, cwd=tmp_path, env=env)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "out" / "paper_hc_p5.hpp").read_text().startswith("/*\n * Generated by hcsynth")
    p = subprocess.run([sys.executable, "-c", "import hcsynth.backends.cfamily as c; print(c.template_dir())"],
                       capture_output=True, text=True, cwd=tmp_path, env=env)
    assert p.returncode == 0 and "site-packages" in p.stdout, p.stdout + p.stderr
