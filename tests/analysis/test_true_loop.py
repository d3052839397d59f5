"""hcsynth/analysis/true_loop.py: the shipped controller on the true plant (delay, gain, tissue)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

import hcsynth
from hcsynth import design, parse_spec
from hcsynth.cli.report import design_json

from conftest import EXAMPLES, run_cli
from helpers import Oracle, random_box_spec


DELAY3 = EXAMPLES / "hc-p5-delay3.yaml"


PLAIN3 = EXAMPLES / "hc-p5-plain-delay3.yaml"


def test_design_reports_the_mismatch_and_the_true_loop():
    j = design_json(hcsynth.design(hcsynth.load_spec(DELAY3)))
    assert j["delay_samples"] == 3 and j["true_delay_samples"] == 3 and j["true_loop_margins"] is None
    assert set(j["delay_mismatch_margins"]) == {"2", "4"}
    assert j["delay_mismatch_margins"]["4"]["phase_margin_deg"] < j["margins"]["phase_margin_deg"] < \
        j["delay_mismatch_margins"]["2"]["phase_margin_deg"]
    p = design_json(hcsynth.design(hcsynth.load_spec(PLAIN3)))
    assert p["true_loop_margins"]["phase_margin_deg"] == pytest.approx(21.0, abs=0.1)
    code, out, err = run_cli("design", PLAIN3)
    assert code == 0 and "with the true delay of 3 samples" in out and "design for the delay" in err


def test_a_loop_unstable_at_its_simulation_delay_is_called_unstable(tmp_path):
    """Issue 28 item 1: the paper's design with simulation.delay_samples 20 has gain interval
    [0, 0] and peaks at 8.8e4 N, yet design warned 'PM 143.19 deg, GM 4.14 dB' and compare
    printed them. The verdict comes from the eigenvalues."""
    import json

    from conftest import EXAMPLES, run_cli

    data = yaml.safe_load((EXAMPLES / "paper-hc-p5.yaml").read_text())
    for delay in (20, 30, 50):
        data["simulation"]["delay_samples"] = delay
        p = tmp_path / f"d{delay}.yaml"
        p.write_text(yaml.safe_dump(data))
        code, out, err = run_cli("design", p)
        assert code == 0 and f"true delay of {delay} samples the loop is unstable" in err
        assert "UNSTABLE" in out
        code, out, err = run_cli("design", p, "--json")
        tl = json.loads(out)["true_loop_margins"]
        assert tl["stable"] is False and tl["spectral_radius"] > 1 and tl["phase_margin_deg"] is None
        orc = Oracle(design(parse_spec(p.read_text(), source=str(p))))
        assert orc.radius(1.0, delay) == pytest.approx(tl["spectral_radius"], rel=1e-6)
    code, out, err = run_cli("compare", p, "--json")
    row = json.loads(out)["rows"][0]
    assert row["linear_stable"] is False and row["phase_margin_deg"] is None


def test_the_robustness_grid_gives_the_dense_grids_numbers_on_random_boxes(monkeypatch):
    """The per-sample margins on robustness's coarse grid (true_loop.POINTS, with the points it
    adds at narrow resonances and dips) equal those on the design report's 8000-point grid to
    1e-9, over random designs of every law (some scheduled) and drawn loops of their boxes:
    the evidence for the grid's size (docs/method.md, "Margins")."""
    from hcsynth.analysis import true_loop
    from hcsynth.errors import HcsynthError
    from hcsynth.robust.sampling import draw_samples

    g = np.random.default_rng(25)
    compared = finite = 0
    for i in range(30):
        try:
            d = design(parse_spec(random_box_spec(g, i), source=f"<random {i}>"))
        except HcsynthError:
            continue
        samples = draw_samples(d.spec.uncertainty, np.arange(40), "beta")
        coarse = true_loop.linear_analysis(d, samples)
        with monkeypatch.context() as m:
            m.setattr(true_loop, "POINTS", 8000)
            dense = true_loop.linear_analysis(d, samples)
        for k, v in dense.items():
            a, b = np.asarray(coarse[k], dtype=float), np.asarray(v, dtype=float)
            same = (np.isnan(a) & np.isnan(b)) | (np.abs(a - b) <= 1e-9 * np.maximum(1.0, np.abs(b)))
            assert same.all(), (i, k, a[~same][:3], b[~same][:3])
        compared += 1
        finite += int(np.isfinite(dense["phase_margin_deg"]).sum())
    assert compared >= 25 and finite >= 300
