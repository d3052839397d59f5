"""hcsynth tune end to end: the tuned spec (only knobs changed, each commented, the header with
the command), the trace, the JSON, the plot; an infeasible search exits 1 writing nothing; bad
input one line and exit 2."""

from __future__ import annotations

import csv
import io
import json
import os

import pytest
import yaml

from hcsynth import load_spec

from conftest import EXAMPLES, run_cli


def _spec_file(tmp_path, delays=(0,)):
    spec = load_spec(EXAMPLES / "robust-hc-p5.yaml")
    m = spec.as_mapping()
    m["simulation"]["duration"] = 2.0
    m["uncertainty"]["robot"]["delay_samples"] = {"dist": "choice", "values": list(delays)}
    path = tmp_path / "small.yaml"
    path.write_text(yaml.safe_dump(m, sort_keys=False))
    return path


SMALL = ["--budget", "6", "--starts", "2", "--samples", "24", "--fresh-samples", "48", "--seed", "3",
         "--engine", "numpy"]


def test_tune_writes_the_tuned_spec_its_trace_and_json_and_robustness_agrees(tmp_path):
    spec = _spec_file(tmp_path)
    out, trace, plot = tmp_path / "tuned.yaml", tmp_path / "trace.csv", tmp_path / "tune.png"
    code, stdout, err = run_cli("tune", spec, "-o", out, "--require", "p_unstable<=0", *SMALL, "--csv", trace,
                                "--plot", plot, "--json", "--quiet")
    assert code == 0, err
    j = json.loads(stdout)
    assert j["tuned_spec"] == str(out) and j["evaluations"] == 6 and j["best"]["feasible"]
    rows = list(csv.DictReader(io.StringIO(trace.read_text())))
    assert len(rows) == 6 and float(rows[j["best"]["index"]]["rise_time_s.p95"]) == pytest.approx(j["best"]["objective"])
    text = out.read_text()
    assert text.startswith("# tuned by: hcsynth tune ") and "--require 'p_unstable<=0'" in text.splitlines()[0]
    tuned = load_spec(out)  # a spec like any other
    for line in text.splitlines():
        if "# tuned; was" in line:
            assert line.split(":")[0].strip() in ("poles", "Qx", "Qp", "R", "K", "lambda", "beta"), line
    assert tuned.uncertainty == load_spec(spec).uncertainty
    # an independent process measures the same on the fresh draws
    code, rs, err = run_cli("robustness", out, "--samples", "48", "--seed", "4", "--engine", "numpy", "--json",
                            "--quiet", "--require", "p_unstable<=0")
    assert code == 0, err
    r = json.loads(rs)
    assert r["metrics"]["rise_time_s"]["p95"] == pytest.approx(j["fresh"]["rise_time_s.p95"], rel=1e-12)
    assert plot.stat().st_size > 10_000
    assert oct(out.stat().st_mode & 0o777) == oct(0o666 & ~0o022)


def test_an_infeasible_search_exits_1_and_writes_nothing(tmp_path):
    spec = _spec_file(tmp_path)
    out = tmp_path / "tuned.yaml"
    code, stdout, err = run_cli("tune", spec, "-o", out, "--require", "rise_time_s.p95<=0.001", *SMALL, "--quiet")
    assert code == 1 and not out.exists()
    assert err.count("\n") == 1 and "rise_time_s.p95<=0.001" in err and "closest" in err and "its knobs: pole1" in err
    assert "NOT FOUND" in stdout


@pytest.mark.parametrize("args, field", [
    (["--free", "gains"], "--free"), (["--budget", "0"], "--budget"), (["--objective", "bogus.p5"], "--objective"),
    (["--require", "p_unstable<"], "--require"), (["--samples", "-3"], "--samples")])
def test_bad_input_is_one_line_and_exit_2(tmp_path, args, field):
    spec = _spec_file(tmp_path)
    out = tmp_path / "tuned.yaml"
    code, _, err = run_cli("tune", spec, "-o", out, *args, "--quiet")
    assert code == 2 and err.count("\n") == 1 and field in err and not out.exists(), err


def test_a_spec_without_uncertainty_is_refused(tmp_path):
    code, _, err = run_cli("tune", EXAMPLES / "paper-hc-p5.yaml", "-o", tmp_path / "t.yaml", "--quiet")
    assert code == 2 and "uncertainty" in err and err.count("\n") == 1
    assert not os.path.exists(tmp_path / "t.yaml")
