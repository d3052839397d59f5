"""`hcsynth robustness`, end to end: workers, JSON, CSV, plots, requirements, the worst case."""

import json
import pytest
import yaml

import hcsynth

from conftest import EXAMPLES, run_cli


ROBUST = EXAMPLES / "robust-hc-p5.yaml"


def test_the_command_with_workers_json_csv_plot_requirements_and_the_worst_case(tmp_path):
    csv, png, worst = tmp_path / "r.csv", tmp_path / "r.png", tmp_path / "worst.yaml"
    code, out, err = run_cli("robustness", ROBUST, "--samples", "60", "--workers", "2", "--json", "--csv", csv,
                             "--plot", png, "--emit-worst", worst, "--require", "p_unstable<=1",
                             "--require", "mfe_n.p95<100")
    assert code == 0, err
    s = json.loads(out)
    assert s["samples"] == 60 and s["workers"] == 2 and s["engine"] == "c" and s["hcsynth_version"]
    for k in ("p_unstable", "p_contact_loss", "p_force_limit", "p_saturated", "p_overshoot"):
        assert 0 <= s[k] <= 1
    assert set(s["metrics"]) >= {"rise_time_s", "overshoot_n", "mfe_n", "std_n", "gain_margin_db",
                                 "gain_margin_low_db", "phase_margin_deg", "delay_margin_samples"}
    assert all(r["holds"] for r in s["requirements"])
    rows = csv.read_text().splitlines()
    assert len(rows) == 61 and rows[0].startswith("index,")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 50000
    # the worst sample, as a plain spec, is reproduced by hcsynth simulate
    w = hcsynth.load_spec(worst)
    assert w.uncertainty is None
    tr = hcsynth.simulate(hcsynth.design(w))
    m = hcsynth.metrics(tr, w.simulation.reference)
    assert m["mfe_n"] == pytest.approx(s["worst"]["metrics"]["mfe_n"], rel=1e-9)
    # a failing requirement exits 1 and names it; a bad one exits 2
    code, out, err = run_cli("robustness", ROBUST, "--samples", "20", "--require", "p_unstable<=0")
    assert code == 1 and "p_unstable<=0" in err and len(err.strip().splitlines()) == 1
    code, _, err = run_cli("robustness", ROBUST, "--samples", "4", "--require", "__import__('os')<1")
    assert code == 2 and "--require" in err


def test_a_drawn_heart_rate_is_plotted_against_the_hold_error(tmp_path):
    """robustness --plot with uncertainty.surface: the hold error's histogram and each metric
    against the drawn frequency scale (a valid PNG; looked at by hand, as every plot)."""
    from helpers import png_ok

    png = tmp_path / "drift.png"
    code, out, err = run_cli("robustness", EXAMPLES / "motion" / "heartbeat-drift.yaml", "--samples", "16",
                             "--plot", png)
    assert code == 0, err
    png_ok(png)
    assert "hold_rms_error_n" in out  # the moving surface's row in the text too


def test_robustness_and_certify_read_the_specs_own_requirements(tmp_path):
    """The spec's requirements: robustness evaluates those a robustness run measures (with their
    ids and texts; exit 1 when one fails) and leaves the dossier's (verified ...) to hcsynth report;
    certify evaluates certified."""
    data = yaml.safe_load((EXAMPLES / "robust-hc-p5.yaml").read_text())
    data["requirements"] = [{"id": "SR-1", "text": "no loop unstable", "require": "p_unstable<=0"}, "verified",
                            {"id": "SR-3", "require": "certified"}]
    spec = tmp_path / "s.yaml"
    spec.write_text(yaml.safe_dump(data))
    code, out, err = run_cli("robustness", spec, "--samples", "40", "--json", "--quiet")
    doc = json.loads(out)
    assert code == 1 and "p_unstable<=0" in err
    assert [(r["id"], r["requirement"], r["holds"]) for r in doc["requirements"]] == [
        ("SR-1", "p_unstable<=0", doc["p_unstable"] <= 0), ("SR-3", "certified", False)]
    assert doc["requirements"][0]["text"] == "no loop unstable" and doc["certificate"]["verdict"] == "refuted"
    code, out, err = run_cli("certify", spec, "--json", "--quiet")
    assert code == 1 and json.loads(out)["requirements"] == [
        {"id": "SR-3", "text": "", "requirement": "certified", "measured": "refuted", "holds": False}]
