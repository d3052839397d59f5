"""`hcsynth compare`, end to end."""

import json
import pytest

import hcsynth

from helpers import png_ok
from conftest import EXAMPLES, run_cli


PAPER = sorted(EXAMPLES.glob("paper-*.yaml"))


DELAY3 = EXAMPLES / "hc-p5-delay3.yaml"


PLAIN3 = EXAMPLES / "hc-p5-plain-delay3.yaml"


def test_compare_reproduces_the_papers_nine_designs_in_one_command(tmp_path):
    assert len(PAPER) == 9
    png, csv = tmp_path / "fig11.png", tmp_path / "cmp.csv"
    code, out, err = run_cli("compare", *PAPER, "--plot", png, "--csv", csv)
    assert code == 0, err
    lines = out.strip().splitlines()
    assert len(lines) == 2 + 9
    assert all(m in out for m in ("hunt_crossley", "kelvin_boltzmann", "elastic"))
    assert err == ""  # no progress when stderr is not a terminal
    png_ok(png)
    assert len(csv.read_text().splitlines()) == 10


def test_compare_json_rows_match_simulate_and_design(tmp_path):
    code, out, err = run_cli("compare", EXAMPLES / "paper-hc-p5.yaml", EXAMPLES / "paper-kb-p5.yaml", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["hcsynth_version"] and doc["format_version"] >= 3
    rows = doc["rows"]
    assert [r["name"] for r in rows] == ["paper_hc_p5", "paper_kb_p5"]
    _, sim, _ = run_cli("simulate", EXAMPLES / "paper-kb-p5.yaml", "--json")
    _, des, _ = run_cli("design", EXAMPLES / "paper-kb-p5.yaml", "--json")
    sim, des = json.loads(sim), json.loads(des)
    from hcsynth.sim.metrics import Metrics  # noqa: F401  (the metric keys are shared)

    for k in ("rise_time_s", "overshoot_n", "mfe_n", "std_n", "peak_n", "final_error_n"):
        assert rows[1][k] == sim[k]
    assert sim["name"] == "paper_kb_p5" and sim["hcsynth_version"] and sim["format_version"] >= 1
    assert set(sim["safety"]) >= {"faults_seen", "saturated_s", "out_of_contact_s", "peak_n", "force_max_n",
                                  "contact_loss", "force_limit", "saturated", "unstable"}
    assert rows[1]["gain_margin_db"] == des["margins"]["gain_margin_db"]
    assert rows[1]["phase_margin_deg"] == des["margins"]["phase_margin_deg"]


def test_compare_stops_at_a_bad_spec_with_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: 1\n")
    code, out, err = run_cli("compare", EXAMPLES / "paper-hc-p5.yaml", bad)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "bad.yaml" in err


def test_compare_shows_the_delay_and_the_margins_with_it():
    code, out, err = run_cli("compare", EXAMPLES / "paper-hc-p5.yaml", DELAY3, PLAIN3)
    assert code == 0, err
    rows = {line.split()[0]: line for line in out.splitlines()[2:]}
    assert " 3/3 " in rows["hc_p5_delay3"] and " 0/3 " in rows["hc_p5_plain_delay3"]
    assert rows["hc_p5_plain_delay3"].split()[-2] == "21.01" and " hunt_crossley " in rows["hc_p5_delay3"]
    d = hcsynth.design(hcsynth.load_spec(PLAIN3))  # the last column: the disk margin of the loop with its true delay
    assert float(rows["hc_p5_plain_delay3"].split()[-1]) == pytest.approx(d.margins_with_delay(3).disk.alpha, abs=5e-4)
