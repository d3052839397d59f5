"""`hcsynth simulate`, end to end: JSON, CSV, plots, the safety summary and its exit code."""

from __future__ import annotations

import json
import math
import numpy as np
import pytest
import yaml

from conftest import EXAMPLES, run_cli


SIM_KEYS = {"rise_time_s", "overshoot_n", "mfe_n", "std_n", "peak_n", "final_error_n"}


SCHED = EXAMPLES / "hc-p5-scheduled.yaml"


# scipy warns that a transfer function's leading numerator coefficient is tiny (the ZOH's): its roots stay exact
pytestmark = pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")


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


@pytest.mark.parametrize("ext,magic", [("png", b"\x89PNG"), ("pdf", b"%PDF"), ("svg", b"<?xml")])
def test_the_plot_format_follows_the_extension(ext, magic, tmp_path):
    p = tmp_path / f"step.{ext}"
    code, out, err = run_cli("simulate", EXAMPLES / "paper-hc-p5.yaml", "--plot", p)
    assert code == 0, err
    assert p.read_bytes()[:len(magic)] == magic


def test_an_unknown_plot_extension_is_refused_before_any_work(tmp_path):
    code, out, err = run_cli("design", EXAMPLES / "paper-hc-p5.yaml", "--plot", tmp_path / "x.jpg")
    assert code == 2 and out == "" and "--plot" in err and ".svg" in err
    assert not (tmp_path / "x.jpg").exists()


def test_simulate_shows_the_safety_summary_and_fails_on_request(tmp_path):
    """A run that saturates, trips the force limit and is unstable with its true delay: shown in
    the text and JSON, and --fail-on turns it into exit 1 naming what happened."""
    import json

    import yaml

    from conftest import spec_dict

    d = spec_dict(design={"poles": [-8.0, -8.0]}, limits={"u_max": 2.0, "force_max": 5.2},
                  simulation={"delay_samples": 5})
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(d))
    code, out, err = run_cli("simulate", p, "--json", "--fail-on", "none")
    assert code == 0, err
    safe = json.loads(out)["safety"]
    assert safe["faults_seen"] == ["FORCE_LIMIT", "SATURATED"] and safe["saturated_s"] > 1.0
    assert safe["force_limit"] and safe["saturated"] and safe["unstable"] and not safe["contact_loss"]
    assert safe["peak_n"] > safe["force_max_n"] == 5.2
    code, out, err = run_cli("simulate", p, "--fail-on", "contact_loss,unstable")
    assert code == 1 and "FLAGGED: force_limit, saturated, unstable" in out
    assert err.strip().splitlines()[-1].endswith("--fail-on unstable")
    code, _, err = run_cli("simulate", EXAMPLES / "paper-hc-p5.yaml", "--fail-on", "contact_loss,force_limit,"
                                                                                  "saturated,unstable")
    assert code == 0, err
    code, _, err = run_cli("simulate", p, "--fail-on", "typo")
    assert code == 2 and "--fail-on" in err


def test_simulate_fails_on_instability_by_default(tmp_path):
    """Issue 21: simulate exited 0 on a flagged instability unless --fail-on was given."""
    from conftest import EXAMPLES, run_cli

    data = yaml.safe_load((EXAMPLES / "paper-hc-p5.yaml").read_text())
    data["simulation"]["delay_samples"] = 20
    p = tmp_path / "d20.yaml"
    p.write_text(yaml.safe_dump(data))
    code, out, err = run_cli("simulate", p)
    assert code == 1 and "--fail-on unstable" in err and "FLAGGED:" in out
    code, out, err = run_cli("simulate", p, "--fail-on", "none")
    assert code == 0
    code, out, err = run_cli("simulate", EXAMPLES / "paper-hc-p5.yaml")
    assert code == 0 and "static error" in out


def test_simulate_records_plots_and_writes_the_filtered_reference(tmp_path):
    """simulate --csv has rf last (from the first force to r exactly), --plot draws it; a spec
    without the filter keeps the contract's columns."""
    from helpers import png_ok

    csv, png = tmp_path / "s.csv", tmp_path / "s.png"
    code, out, err = run_cli("simulate", SCHED, "--csv", csv, "--plot", png)
    assert code == 0, err
    rows = csv.read_text().splitlines()
    assert rows[0] == "t,r,F,u,y,p,faults,rf"
    data = np.array([[float(v) for v in row.split(",")] for row in rows[1:]])
    assert data[0, 7] == data[0, 4]  # rf(0) = y0 (at rest: the first measured force)
    assert data[-1, 1] == 20.0 and 0 < 20.0 - data[-1, 7] < 19.5 * math.exp(-2.5 * 5.5)  # the 20 N zero's pace
    step = np.nonzero(data[:, 1] == 20.0)[0][0]
    assert np.all(np.diff(data[step:, 7]) >= 0) and data[step + 100, 7] < 19.0  # the filter rises, no jump
    png_ok(png)
    code, out, err = run_cli("simulate", EXAMPLES / "paper-hc-p5.yaml", "--csv", csv)
    assert csv.read_text().splitlines()[0] == "t,r,F,u,y,p,faults"


def test_simulate_reports_the_hold_error_and_the_contacts_of_a_moving_surface(tmp_path):
    """Issue 26, item 5: the hold error from 2 s after the step, the first contact and every
    re-contact with its peak, in the JSON (units in the keys), the text and the CSV (x, x_surf)."""
    spec = EXAMPLES / "motion" / "paper-retreat.yaml"
    csv = tmp_path / "r.csv"
    code, out, err = run_cli("simulate", spec, "--json", "--csv", csv)
    assert code == 0, err
    m = json.loads(out)
    rows = [r.split(",") for r in csv.read_text().splitlines()]
    assert rows[0][-2:] == ["x", "x_surf"]
    t, F = np.array([float(r[0]) for r in rows[1:]]), np.array([float(r[2]) for r in rows[1:]])
    xs = np.array([float(r[-1]) for r in rows[1:]])
    assert xs[0] == 0.0 and xs[-1] == 0.01  # the recorded retreat, held at its end
    hold = t >= 0.5 + 2.0
    assert m["hold_rms_error_n"] == pytest.approx(math.sqrt(np.mean((F[hold] - 5.0) ** 2)), rel=1e-9)
    assert m["hold_max_error_n"] == pytest.approx(np.max(np.abs(F[hold] - 5.0)), rel=1e-9)
    sf = m["safety"]
    assert sf["contact_time_s"] == 0.0 and sf["n_recontacts"] == 1 and sf["contact_loss"]
    back = int(np.argmax((t > 3.0) & (F > 0)))
    assert sf["recontacts"][0]["t_s"] == pytest.approx(t[back]) and sf["recontacts"][0]["peak_n"] == pytest.approx(
        np.max(F[back:]), rel=1e-12)
    code, text, err = run_cli("simulate", spec)
    first = sf["recontacts"][0]
    assert "hold error           rms" in text and f"1 re-contact(s), peaks {first['peak_n']:.3g} N at {first['t_s']:.3f} s" in text
    assert "not judged: the surface moves" in text


def test_simulate_reports_the_modes_of_the_life_cycle(tmp_path):
    """Issue 26, item 5: `modes` [{t, mode}] (t also as t_s), the mode at the first sample and after
    each change, as the CSV's per-sample mode column says; engaged_s, n_losses; the text line;
    the plot with the modes is written."""
    spec = EXAMPLES / "hc-p5-lifecycle.yaml"
    csv, png = tmp_path / "l.csv", tmp_path / "l.png"
    code, out, err = run_cli("simulate", spec, "--json", "--csv", csv, "--plot", png)
    assert code == 0, err
    sf = json.loads(out)["safety"]
    rows = [r.split(",") for r in csv.read_text().splitlines()]
    assert rows[0][-1] == "mode"
    t = np.array([float(r[0]) for r in rows[1:]])
    mode = np.array([int(r[-1]) for r in rows[1:]])
    at = [0] + [k for k in range(1, len(mode)) if mode[k] != mode[k - 1]]
    names = {1: "approach", 2: "contact", 4: "lost"}
    assert sf["modes"] == [{"t": float(t[k]), "t_s": float(t[k]), "mode": names[int(mode[k])]} for k in at]
    assert sf["n_mode_changes"] == len(at) - 1 == 4 and sf["n_losses"] == 1
    assert sf["engaged_s"] == float(t[np.argmax(mode == 2)])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    code, text, err = run_cli("simulate", spec)
    assert "modes                approach 0.000 s -> contact" in text and "1 contact loss(es)" in text
