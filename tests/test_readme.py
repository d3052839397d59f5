"""Every claim of the README: its console blocks re-run, its figures measured again."""

from __future__ import annotations

import glob
import json
import numpy as np
import os
import pytest
import re
import subprocess
import sys

import hcsynth
from hcsynth import design, load_spec
from hcsynth.analysis.certify import certify
from hcsynth.robust.run import robustness

from conftest import ROOT, run_cli, EXAMPLES


README = (ROOT / "README.md").read_text()


def console_blocks():
    """(command words, expected output) for every `$ hcsynth ...` in a console block."""
    out = []
    for block in re.findall(r"```console\n(.*?)```", README, re.S):
        cmd, lines = None, []
        for line in block.splitlines() + ["$ end"]:
            if line.startswith("$ "):
                if cmd:
                    out.append((cmd, "\n".join(lines).strip("\n")))
                cmd, lines = line[2:].split(), []
            else:
                lines.append(line)
    return [(c, o) for c, o in out if c[0] == "hcsynth"]


BLOCKS = console_blocks()


DELAY3 = EXAMPLES / "hc-p5-delay3.yaml"


ROBUST = EXAMPLES / "robust-hc-p5.yaml"


ROBUST = ROOT / "examples" / "robust-hc-p5.yaml"


def test_the_readme_shows_the_main_commands():
    shown = {c[1] for c, _ in BLOCKS}
    assert {"design", "simulate", "generate", "verify", "compare"} <= shown


@pytest.mark.parametrize("words,expected", BLOCKS, ids=[" ".join(c[1:3]) for c, _ in BLOCKS])
def test_each_readme_command_prints_what_the_readme_shows(words, expected, tmp_path):
    args = [w.replace("out/", f"{tmp_path}/out/") if w.startswith("out/") else w for w in words[1:]]
    args = [str(tmp_path / a) if a.endswith(".png") else a for a in args]
    if any(a.startswith("zwick/") for a in args):  # the measured tests' folder (docs/data.md)
        from conftest import zwick_dir

        args = [str(zwick_dir() / a[len("zwick/"):]) if a.startswith("zwick/") else a for a in args]
    for pattern in [a for a in args if "*" in a]:  # the shell expands the globs (from the repository's root)
        matches = sorted(os.path.relpath(p, ROOT) for p in glob.glob(str(ROOT / pattern)))
        assert matches, f"{pattern} matches nothing"
        i = args.index(pattern)
        args[i:i + 1] = matches
    code, out, err = run_cli(*args)
    assert code == 0, err
    assert out.strip("\n").replace(f"{tmp_path}/", "") == expected


def test_the_python_api_example_runs(tmp_path):
    code = re.search(r"## Python API\n\n```python\n(.*?)```", README, re.S).group(1)
    code = code.replace('"out/', f'"{tmp_path}/out/')
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert p.returncode == 0, p.stderr
    pm, mfe = (float(v) for v in p.stdout.split())
    assert 0 < pm < 90 and 0 < mfe < 1
    assert sorted(f.name for f in (tmp_path / "out" / "hc_p8").iterdir()) == \
        ["CMakeLists.txt", "paper_hc_p5.c", "paper_hc_p5.h"]


def test_the_first_command_is_setup_generate_verify():
    first = README.split("```sh\n", 1)[1].splitlines()[0]
    assert first.startswith("bash .ci/setup && .venv/bin/hcsynth generate examples/paper-hc-p5.yaml -o ")
    assert first.endswith("&& .venv/bin/hcsynth verify examples/paper-hc-p5.yaml")
    assert README.split("```sh\n", 1)[1].splitlines()[1] == "bash .ci/run"


def test_the_readme_c_api_is_the_generated_headers():
    """Every function the README's C API block declares is declared in the generated header."""
    from conftest import make_spec
    from hcsynth import backends, design, lower

    block = re.search(r"```c\ntypedef double hc_p5_real;(.*?)```", README, re.S).group(1)
    names = set(re.findall(r"\b(hc_p5_[a-z_]+)\(", block))
    assert {"hc_p5_init", "hc_p5_step", "hc_p5_faults", "hc_p5_active_state", "hc_p5_state_size"} <= names
    header = backends.render(lower(design(make_spec(name="hc_p5")), "double"), "c")["hc_p5.h"]
    for n in names:
        assert re.search(rf"\b{n}\(", header), n


def test_the_readme_delay_claims_hold():
    aware = hcsynth.design(hcsynth.load_spec(DELAY3))
    free = hcsynth.design(hcsynth.load_spec(EXAMPLES / "paper-hc-p5.yaml"))
    mfe = [hcsynth.metrics(hcsynth.simulate(d), d.spec.simulation.reference)["mfe_n"] for d in (aware, free)]
    assert round(100 * (mfe[0] / mfe[1] - 1), 1) == 1.1
    assert round(aware.margins_with_delay(2).phase_margin_deg, 1) == 67.1
    assert round(aware.margins_with_delay(4).phase_margin_deg, 1) == 49.7
    per_sample = [free.margins_with_delay(k).phase_margin_deg for k in range(6)]
    assert all(13.5 < a - b < 14.5 for a, b in zip(per_sample, per_sample[1:5]))
    assert not free.loop(plant=free.undelayed, delay=5).stable()


def test_the_readme_findings_hold(tmp_path):
    """README, "Robustness": no delay, nothing unstable; one sample, unstable only above 10 N;
    two samples, unstable only above 5 N and all of it above 15 N."""
    full = robustness(hcsynth.load_spec(ROBUST), engine="c")
    per = full.per_sample
    assert full.summary["samples"] == 1000 and abs(full.summary["p_unstable"] - 0.585) < 1e-9
    d, f, u = per["delay_samples"], per["final_n"], per["unstable"]
    assert not u[d == 0].any()
    assert u[d == 1].any() and not u[(d == 1) & (f < 10)].any()
    assert not u[(d == 2) & (f < 5)].any() and u[(d == 2) & (f >= 15)].all()
    assert 0.81 <= min(u[d == k].mean() for k in (3, 4, 5)) and max(u[d == k].mean() for k in (3, 4, 5)) <= 0.92
    assert full.summary["metrics"]["mfe_n"]["max"] < 0.9
    pm = full.summary["metrics"]["phase_margin_deg"]
    stable0 = (d == 0) & ~u
    assert 26 <= np.min(per["phase_margin_deg"][stable0]) and np.max(per["phase_margin_deg"][stable0]) <= 72
    assert abs(u[(d == 1) & (f >= 15)].mean() - 0.63) < 0.01 and abs(u[d == 1].mean() - 0.22) < 0.01
    g = per["robot_gain"]
    assert abs(u[(d == 1) & (g < 0.9)].mean() - 0.13) < 0.01 and abs(u[(d == 1) & (g >= 1.1)].mean() - 0.28) < 0.01
    assert pm["max"] <= 72


def test_the_readme_step_comparison_meets_the_goal_in_one_plot(tmp_path):
    """The README's compare: the scheduled controller's overshoot under 5 % of the 0.5 -> 20 N
    step, the unfiltered one's above, the 5 N design made without the delay oscillating; one plot."""
    from helpers import png_ok

    png = tmp_path / "steps.png"
    specs = [EXAMPLES / f"{n}.yaml" for n in ("hc-p5-scheduled", "hc-p5-scheduled-unfiltered",
                                              "hc-p5-20n-delay1-designed", "hc-p5-20n-delay1")]
    code, out, err = run_cli("compare", *specs, "--json", "--plot", png)
    assert code == 0, err
    rows = {r["name"]: r for r in json.loads(out)["rows"]}
    assert rows["hc_p5_sched"]["overshoot_n"] / 19.5 < 0.05
    assert rows["hc_p5_sched_unfiltered"]["overshoot_n"] / 19.5 > 0.05
    assert rows["hc_p5_20n_delay1"]["overshoot_n"] > 19.5  # the oscillation grows past twice the set-point
    png_ok(png)
    # a scheduled row's margins are the worst frozen-point ones design names, not the 5 N design's
    _, des, _ = run_cli("design", specs[0], "--json")
    frozen = json.loads(des)["schedule"]["frozen"]
    assert rows["hc_p5_sched"]["phase_margin_deg"] == frozen["worst_phase_margin"]["phase_margin_deg"]
    assert rows["hc_p5_sched"]["gain_margin_db"] == frozen["worst_gain_margin"]["gain_margin_db"]
    assert rows["hc_p5_sched"]["schedule_n"] == [2.0, 5.0, 10.0, 20.0] and rows["hc_p5_20n_delay1"]["schedule_n"] is None
    assert rows["hc_p5_sched"]["phase_margin_deg"] < json.loads(des)["margins"]["phase_margin_deg"]


def test_the_readme_figures_of_the_robust_example():
    """README, "Certification": no delay proved, the first counterexample a corner with one sample
    (the soft, damped end of Table 2 at 20 N and gain 1.3), the scheduled example proved with a
    gain margin between 8.8 and 9.5 dB."""
    c = certify(design(load_spec(ROBUST)))
    assert c.verdict == "refuted" and c.elapsed_s < 5.0
    assert [m["verdict"] for m in c.method] == ["proved", "refuted"]
    ce = c.counterexample
    assert ce["delay_samples"] == 1 and ce["force_n"] == 20.0 and ce["robot_gain"] == 1.3
    assert ce["tissue"]["K"] == pytest.approx(904.77) and ce["tissue"]["lambda"] == pytest.approx(45836.27)
    assert ce["tissue"]["beta"] == pytest.approx(1.14) and round(ce["spectral_radius"], 3) == 1.434
    s = certify(design(load_spec(ROOT / "examples" / "hc-p5-scheduled.yaml")))
    gm = s.worst["gain_margin_db"]
    assert s.verdict == "proved" and round(gm["lower"], 1) >= 8.7 and round(gm["upper"], 1) == 9.5




def test_the_readme_motion_table_is_what_simulate_and_design_say():
    """README, "Moving tissue": each row's hold errors (without and with design.motion) and the
    margins with it, recomputed from the examples it names."""
    from hcsynth.sim.metrics import metrics

    table = re.search(r"\| surface motion \|.*?\n\n", README, re.S).group(0)
    rows = [r for r in table.splitlines()[2:] if r.startswith("|")]
    pairs = [("robust-tone", "robust-tone-model"), ("paper-heartbeat", "heartbeat-model")]
    assert len(rows) == len(pairs)
    for row, (plain, modelled) in zip(rows, pairs):
        cells = [c.strip() for c in row.strip("|").split("|")]
        a, b = (hcsynth.design(hcsynth.load_spec(EXAMPLES / "motion" / f"{n}.yaml")) for n in (plain, modelled))
        ea, eb = (metrics(hcsynth.simulate(d), d.spec.simulation.reference)["hold_rms_error_n"] for d in (a, b))
        assert cells[1] == f"{ea:.3f} N" and cells[2] == f"{eb:.{3 if eb > 0.001 else 5}f} N"
        assert cells[3] == f"{b.margins.phase_margin_deg:.1f} deg / {b.margins.gain_margin_db:.1f} dB"
