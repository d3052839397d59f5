"""Hardening: designs that are not what was asked are refused, constants a type cannot hold are
refused, extreme numbers end in one line and exit 2 quickly, YAML reads numbers as YAML 1.2
does and refuses duplicate keys, fast-math builds are refused."""

import re
import shutil
import subprocess
import time

import numpy as np
import pytest
import yaml

from conftest import EXAMPLES, render, run_cli, spec_dict

PAPER = yaml.safe_load((EXAMPLES / "paper-hc-p5.yaml").read_text())


def spec_file(tmp_path, data, name="s.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


def one_line_exit_2(args, field, seconds=5.0):
    t0 = time.monotonic()
    code, out, err = run_cli(*args)
    assert time.monotonic() - t0 < seconds, err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert f": {field}:" in err, err
    return err


@pytest.mark.parametrize("gamma", [1e-9, 1e-10])
def test_an_ill_conditioned_placement_is_refused(gamma, tmp_path):
    d = spec_dict(contact={"model": "kelvin_boltzmann", "K": 1000.0, "eta": 100.0, "gamma": gamma},
                  design={"poles": [-5.0, -5.0, -25.0]})
    p = spec_file(tmp_path, d)
    for cmd in ("design", "generate"):
        args = [cmd, p] + (["-o", tmp_path / "out"] if cmd == "generate" else [])
        one_line_exit_2(args, "design.poles" if gamma == 1e-9 else "observer")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("change,field", [
    ({"observer": {"Qx": 1e-6, "Qp": 1e-2, "R": 1e300}}, "observer"),
    ({"contact": {"model": "hunt_crossley", "K": 1e308, "lambda": 40000.0, "beta": 1.23}}, "contact.K"),
    ({"contact": {"model": "hunt_crossley", "K": 2000.0, "lambda": 40000.0, "beta": 100.0}}, "contact.beta"),
])
def test_extreme_numbers_end_in_one_line_quickly(change, field, tmp_path):
    err = one_line_exit_2(["design", spec_file(tmp_path, {**PAPER, **change})], field)
    assert "CasADi" not in err


@pytest.mark.parametrize("u_max,why", [(1e39, "overflows float"), (1e-320, "underflows float")])
def test_a_float_controller_refuses_constants_it_cannot_hold(u_max, why, tmp_path):
    data = {**PAPER, "limits": {"u_max": u_max, "force_max": 15.0}}
    err = one_line_exit_2(["generate", spec_file(tmp_path, data), "-o", tmp_path / "g", "--precision", "float"],
                          "limits.u_max")
    assert why in err and not (tmp_path / "g").exists()


def test_yaml_numbers_are_read_as_yaml_1_2(tmp_path):
    text = (EXAMPLES / "paper-hc-p5.yaml").read_text().replace("Qx: 1.0e-6", "Qx: 1e-6").replace("K: 2000.0",
                                                                                                  "K: 2e3")
    p = tmp_path / "a.yaml"
    p.write_text(text)
    code, out, err = run_cli("design", p, "--json")
    assert code == 0, err
    q = tmp_path / "octal.yaml"
    q.write_text((EXAMPLES / "paper-hc-p5.yaml").read_text().replace("K: 2000.0", "K: 03720"))
    import hcsynth

    assert hcsynth.load_spec(q).contact.params["K"] == 3720.0  # decimal, not octal
    r = tmp_path / "sexa.yaml"
    r.write_text((EXAMPLES / "paper-hc-p5.yaml").read_text().replace("K: 2000.0", "K: 33:20"))
    one_line_exit_2(["design", r], "contact.K")


def test_duplicate_keys_are_refused_naming_both_lines(tmp_path):
    p = tmp_path / "dup.yaml"
    text = (EXAMPLES / "paper-hc-p5.yaml").read_text()
    p.write_text(text.replace("sample_time: 0.001\n", "sample_time: 0.001\nsample_time: 0.002\n"))
    err = one_line_exit_2(["design", p], "sample_time")
    assert "twice (lines 4 and 5)" in err


def test_deep_nesting_is_one_line(tmp_path):
    p = tmp_path / "deep.yaml"
    p.write_text("name: " + "[" * 1000 + "]" * 1000 + "\n")
    one_line_exit_2(["design", p], "<yaml>")


def test_the_header_refuses_fast_math_builds(tmp_path):
    import hcsynth

    d = hcsynth.design(hcsynth.load_spec(EXAMPLES / "paper-hc-p5.yaml"))
    for name, text in render(d).items():
        (tmp_path / name).write_text(text)
    cc = shutil.which("gcc")
    for flag in ("-ffast-math", "-ffinite-math-only"):
        p = subprocess.run([cc, "-std=c99", flag, "-c", "paper_hc_p5.c", "-o", "x.o"], cwd=tmp_path,
                           capture_output=True, text=True)
        assert p.returncode != 0 and "do not build with -ffast-math" in p.stderr
    assert subprocess.run([cc, "-std=c99", "-O2", "-c", "paper_hc_p5.c", "-o", "x.o"], cwd=tmp_path).returncode == 0


def test_a_fifo_or_a_device_link_in_the_output_folder_neither_blocks_nor_reads_forever(tmp_path):
    import os

    out = tmp_path / "out"
    out.mkdir()
    os.mkfifo(out / "pipe")
    os.symlink("/dev/zero", out / "zero")
    err = one_line_exit_2(["generate", EXAMPLES / "paper-hc-p5.yaml", "-o", out], "-o")
    assert "pipe" in err and "zero" in err


@pytest.mark.parametrize("args,field", [(["--noise", "-1"], "--noise"), (["--noise", "nan"], "--noise"),
                                        (["--sample-time", "0"], "--sample-time"),
                                        (["--sample-time", "100"], "--sample-time"),
                                        (["--sample-time", "1e-9"], "--sample-time"), (["--seed", "-5"], "--seed")])
def test_relaxation_test_refuses_bad_numbers(args, field, tmp_path):
    one_line_exit_2(["relaxation-test", "--tissue", "hunt_crossley", "K=2000", "lambda=40000", "beta=1.23",
                     "-o", tmp_path / "r.csv", *args], field)
    assert not (tmp_path / "r.csv").exists()


@pytest.mark.parametrize("duration,ts", [(1e-4, 0.001), (1e6, 0.001), (6.0, 1e-9)])
def test_simulations_too_short_or_too_long_are_refused_up_front(duration, ts, tmp_path):
    data = {**PAPER, "sample_time": ts, "simulation": {**PAPER["simulation"], "duration": duration}}
    if duration < 1:
        data["simulation"]["reference"] = {"initial": 0.5, "final": 5.0, "step_time": 0.0}
    one_line_exit_2(["simulate", spec_file(tmp_path, data)], "simulation.duration", seconds=5.0)


def test_json_never_carries_infinity_or_nan(tmp_path):
    import json

    d = spec_dict(contact={"model": "elastic", "K": 628.92})
    code, out, err = run_cli("design", spec_file(tmp_path, d), "--json")
    assert code == 0, err
    assert "Infinity" not in out and "NaN" not in out
    json.loads(out)


def test_a_csv_cell_with_an_underscore_is_not_a_number(tmp_path):
    p = tmp_path / "u.csv"
    p.write_text("t,x,F\n" + "".join(f"{0.01 * k:.2f},0.001,1_0\n" for k in range(60)))
    err = one_line_exit_2(["identify", p, "--model", "elastic"], "line 2")
    assert "'1_0'" in err


def test_unwise_specs_pass_with_a_warning(tmp_path):
    slow = {**PAPER, "design": {"poles": [-1e-4, -1e-4]}}
    code, _, err = run_cli("design", spec_file(tmp_path, slow, "slow.yaml"))
    assert code == 0 and "slower than 1e-3 rad/s" in err
    never = {**PAPER, "design": {"poles": [-1e-300, -1e-300]}}  # z = 1 exactly: refused, not warned
    one_line_exit_2(["design", spec_file(tmp_path, never, "never.yaml")], "design.poles")
    big = {**PAPER, "observer": {**PAPER["observer"], "gain": "time_varying", "P0": 1e300}}
    code, _, err = run_cli("design", spec_file(tmp_path, big, "p0.yaml"))
    assert code == 0 and "observer.P0 = 1e+300" in err


class _Glitchy:
    """The controller behind a force sensor that reads ``value`` once, at sample ``at``."""

    def __init__(self, ctrl, at: int, value: float):
        self.ctrl, self.at, self.value, self.k = ctrl, at, value, 0

    def init(self, y0):
        self.ctrl.init(y0)

    def step(self, y, r):
        self.k += 1
        return self.ctrl.step(self.value if self.k == self.at + 1 else y, r)

    @property
    def active_state(self):
        return self.ctrl.active_state

    @property
    def faults(self):
        return self.ctrl.faults


def test_force_valid_max_keeps_one_sensor_glitch_out_of_the_state():
    """Issue 15 item 12: one 1 ms sample of y = 1e6 N. Without the bound it enters the state;
    with limits.force_valid_max it is ignored (the last command stands) and flagged."""
    from hcsynth import design, load_spec, lower, simulate
    from hcsynth.backends.python import PythonController
    from hcsynth.lower.model import FAULT

    guarded = design(load_spec(EXAMPLES / "hc-p5-glitch-guard.yaml"))
    plain = design(load_spec(EXAMPLES / "paper-hc-p5.yaml"))
    at = 3000  # mid-run, at 3 s, in steady contact
    clean = simulate(guarded)
    hit = simulate(guarded, controller=_Glitchy(PythonController(lower(guarded)), at, 1e6))
    assert hit.faults & FAULT["IMPLAUSIBLE_INPUT"] and not clean.faults & FAULT["IMPLAUSIBLE_INPUT"]
    assert hit.u[at] == hit.u[at - 1]  # the glitch sample returns the last command
    assert np.max(np.abs(hit.F - clean.F)) < 1e-3  # one held sample: the force barely moves
    assert abs(hit.F[-1] - 5.0) < 0.01
    bare = simulate(plain, controller=_Glitchy(PythonController(lower(plain)), at, 1e6))
    assert not bare.faults & FAULT["IMPLAUSIBLE_INPUT"]
    assert np.max(np.abs(bare.F - clean.F)) > 100 * np.max(np.abs(hit.F - clean.F))  # what the bound prevents


def test_force_valid_max_must_sit_above_the_force_limit_and_the_operating_force(tmp_path):
    for lim, needle in (({"force_max": 15.0, "force_valid_max": 15.0}, "above limits.force_max"),
                        ({"force_valid_max": 4.0}, "above operating_point.force"),
                        ({"force_valid_max": -1.0}, "a number > 0")):
        spec = tmp_path / "s.yaml"
        spec.write_text(yaml.safe_dump(spec_dict(limits=lim)))
        code, _, err = run_cli("design", spec)
        assert code == 2 and "limits.force_valid_max" in err and needle in err, err


def test_an_unwritable_output_folder_is_one_line_and_leaves_what_was_there(tmp_path, monkeypatch, capsys):
    """A read-only parent, or a folder the process may not write (root ignores mode bits, so the
    system's refusal is simulated where it is raised: at the temporary folder, at a file)."""
    import errno

    from hcsynth import files
    from hcsynth.cli.main import main

    def refuse(*a, **k):
        raise PermissionError(errno.EACCES, "Permission denied")

    monkeypatch.setattr(files.tempfile, "mkdtemp", refuse)
    assert main(["generate", str(EXAMPLES / "paper-hc-p5.yaml"), "-o", str(tmp_path / "new")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "-o" in err and "cannot be written" in err
    assert not (tmp_path / "new").exists()
    monkeypatch.undo()
    out = tmp_path / "ctl"
    assert main(["generate", str(EXAMPLES / "paper-hc-p5.yaml"), "-o", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()
    monkeypatch.setattr(files, "_write", refuse)
    assert main(["generate", str(EXAMPLES / "paper-kb-p5.yaml"), "-o", str(out), "--force"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".ctl.hcsynth-")]  # no temporary left


# Issue 28: the Python API, check, outputs, sample size, overshoot of a zero step.

def test_the_api_refuses_bad_arguments_naming_them():
    import numpy as np

    import hcsynth

    spec = hcsynth.load_spec(EXAMPLES / "robust-hc-p5.yaml")
    for kw, field in ((dict(samples=0), "uncertainty.samples"), (dict(samples=2.5), "uncertainty.samples"),
                      (dict(seed=-1), "uncertainty.seed"), (dict(engine="gpu"), "engine"),
                      (dict(workers=-1), "workers")):
        with pytest.raises(hcsynth.SpecError, match=field):
            hcsynth.robustness(spec, **{"engine": "numpy", **kw})
    r = hcsynth.robustness(spec, samples=np.int64(3), seed=np.int64(2), engine="numpy")  # numpy integers are integers
    assert r.summary["samples"] == 3 and r.summary["seed"] == 2
    d = hcsynth.design(hcsynth.load_spec(EXAMPLES / "paper-hc-p5.yaml"))
    for kw, field in ((dict(noise_std=-1), "simulation.noise_std"), (dict(duration=-1), "simulation.duration"),
                      (dict(delay_samples=-3), "simulation.delay_samples"),
                      (dict(robot_gain=float("nan")), "simulation.robot_gain")):
        with pytest.raises(hcsynth.SpecError, match=field):
            hcsynth.simulate(d, **kw)
    assert len(hcsynth.simulate(d, duration=np.float64(1.0)).t) == 1000
    s = hcsynth.load_spec(EXAMPLES / "paper-hc-p5.yaml")
    with pytest.raises(hcsynth.SpecError, match="design.poles"):
        s.replace(poles=None)
    assert s.replace(poles=np.array([-6.0, -6.0])).poles == (-6 + 0j, -6 + 0j)


def test_check_on_a_resealed_banner_with_a_forged_precision_is_a_finding(tmp_path):
    from hcsynth.backends.cfamily import seal

    out = tmp_path / "g"
    code, _, err = run_cli("generate", EXAMPLES / "paper-hc-p5.yaml", "-o", out)
    assert code == 0, err
    for f in out.iterdir():  # every file forged and resealed: their banners agree on "quad"
        text = f.read_text().replace("precision:     double", "precision:     quad")
        text = re.sub(r"content sha256: [0-9a-f]{64}", "content sha256: " + "0" * 64, text, count=1)
        f.write_text(seal(text))
    code, out_text, err = run_cli("check", out, EXAMPLES / "paper-hc-p5.yaml")
    assert code == 1 and "unknown precision 'quad'" in out_text and "Traceback" not in err


def test_every_output_path_is_checked_before_any_work(tmp_path):
    ok = tmp_path / "ok.csv"
    code, _, err = run_cli("robustness", EXAMPLES / "robust-hc-p5.yaml", "--samples", "4", "--csv", ok,
                           "--emit-worst", tmp_path / "missing" / "x.yaml")
    assert code == 2 and "--emit-worst" in err and not ok.exists()
    code, _, err = run_cli("simulate", EXAMPLES / "paper-hc-p5.yaml", "--csv", tmp_path, "--fail-on", "none")
    assert code == 2 and "a folder, not a file" in err


def test_a_requirement_resting_on_too_few_samples_says_so_and_intervals_are_exact():
    import scipy.stats

    from hcsynth import load_spec, robustness
    from hcsynth.robust import report as rep
    from hcsynth.robust.summary import clopper_pearson

    s = robustness(load_spec(EXAMPLES / "robust-hc-p5.yaml"), samples=1, engine="numpy").summary
    req = rep.Requirement("p_unstable<=0")
    assert req.holds(s) and "rests on 1 samples" in req.caveat(s)
    assert "caution:" in rep.text(s, [req])
    lo, hi = clopper_pearson(3, 40)  # against scipy's own exact binomial interval
    ci = scipy.stats.binomtest(3, 40).proportion_ci(0.95, method="exact")
    assert (lo, hi) == pytest.approx((ci.low, ci.high), rel=1e-9)
    assert clopper_pearson(0, 1)[1] == pytest.approx(0.975)


def test_a_zero_step_counts_no_rounding_level_overshoot(tmp_path):
    import yaml

    from hcsynth import load_spec, robustness

    data = yaml.safe_load((EXAMPLES / "robust-hc-p5.yaml").read_text())
    data["uncertainty"]["reference"]["final"] = data["simulation"]["reference"]["initial"]
    data["uncertainty"]["robot"]["delay_samples"] = 0
    p = tmp_path / "flat.yaml"
    p.write_text(yaml.safe_dump(data))
    s = robustness(load_spec(p), samples=8, engine="c").summary
    assert s["p_overshoot"] == 0.0


@pytest.mark.parametrize("name", ["Bad-Name", "x_active", "a" * 40, "a\nb: 1"])
def test_init_refuses_a_name_design_would_refuse(name, tmp_path):
    """Issue 28: init --name exited 0 with a spec design refuses (a newline even injected keys)."""
    out = tmp_path / "s.yaml"
    code, _, err = run_cli("init", "--model", "elastic", "--name", name, "-o", out)
    assert code == 2 and "--name" in err and len(err.strip().splitlines()) == 1 and not out.exists()


def test_init_to_a_folder_says_folder(tmp_path):
    code, _, err = run_cli("init", "--model", "elastic", "-o", tmp_path)
    assert code == 2 and "folder" in err and "existing file" not in err


def test_a_compiler_that_is_missing_or_not_for_this_host_is_one_line(monkeypatch, tmp_path):
    """Issue 28: CC=/nonexistent/cc or a cross compiler ended in FileNotFoundError tracebacks; the
    robustness engine's auto choice falls back to numpy when the compiler's output cannot load."""
    from hcsynth.robust import engine

    for cc in ("/nonexistent/cc", "arm-none-eabi-gcc"):
        if cc != "/nonexistent/cc" and shutil.which(cc) is None:
            continue
        monkeypatch.setenv("CC", cc)
        code, _, err = run_cli("verify", EXAMPLES / "paper-hc-p5.yaml", "--target", "c", "--precision", "double")
        assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
        assert not engine.c_engine_available()
    code, out, err = run_cli("robustness", EXAMPLES / "robust-hc-p5.yaml", "--samples", "4")
    assert code == 0 and "engine numpy" in out, err
    code, _, err = run_cli("robustness", EXAMPLES / "robust-hc-p5.yaml", "--samples", "4", "--engine", "c")
    assert code == 2 and len(err.strip().splitlines()) == 1, err
