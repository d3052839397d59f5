"""hcsynth/backends (C and Eigen): goldens, strict compilation, MISRA, and the compiled code
against the Python reference to the last bit."""

from __future__ import annotations

import importlib.metadata
import json
import math
import numpy as np
import os
import pytest
import shutil
import subprocess
import time
import update_goldens

import hcsynth
from hcsynth import backends, design, load_spec, lower
from hcsynth.backends.build import CompiledController, build_shared
from hcsynth.backends.python import PythonController
from hcsynth.backends.toolchain import STRICT_C, STRICT_CXX, eigen_include
from hcsynth.lower.model import FAULT
from hcsynth.verify import drive, fault_inputs, verify

from conftest import EXAMPLES, ROOT, example_paths, reference, render, run_cli, make_design


GCC = shutil.which("gcc")


CLANG = shutil.which("clang")


GXX = shutil.which("g++")


EXAMPLE_NAMES = [p.stem for p in example_paths()]


def need(tool):
    if tool is None:
        pytest.fail("a compiler this test needs is missing: .ci/run installs gcc, g++, clang and libeigen3-dev")
    return tool


@pytest.fixture(scope="module")
def designs():
    return {p.stem: design(load_spec(p)) for p in example_paths()}


def write(tmp_path, d, target="c", precision="double"):
    files = render(d, target, precision)
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    return files


def sh(cmd, cwd):
    p = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    assert p.returncode == 0, f"{' '.join(map(str, cmd))}\n{p.stdout}\n{p.stderr}"
    return p.stdout + p.stderr


FUZZ = r"""
#include <stdio.h>
#include <stdint.h>
#include <string.h>
#include "NAME.h"

static uint64_t rng = 88172645463325252ull;
static uint64_t next(void) { rng ^= rng << 13; rng ^= rng >> 7; rng ^= rng << 17; return rng; }
static double uniform(void) { return (double)(next() >> 11) * (1.0 / 9007199254740992.0); }
static int finite(double v) { return (v - v) == 0.0; }

int main(void)
{
    static const double specials[] = {0.0, 1e300, -1e300, 1e38, -1e38, 3.4e38, 1e-300, 5.0, -5.0};
    NAME_state s;
    double nan, inf;
    long k, bad = 0;
    memset(&nan, 0xff, sizeof nan);  /* a quiet NaN */
    inf = 1e308 * 10.0;
    NAME_init(&s, 0.5);
    for (k = 0; k < 100000; ++k) {
        double y, r, u;
        unsigned kind = (unsigned)(next() % 8u), before = NAME_faults(&s);
        y = 50.0 * uniform() - 10.0;
        r = 20.0 * uniform();
        if (kind == 0) y = nan;
        if (kind == 1) r = (next() & 1u) ? inf : -inf;
        if (kind == 2) y = specials[next() % 9u];
        if (kind == 3) { y = 1e6 * (uniform() - 0.5); r = 1e6 * uniform(); }
        u = (double)NAME_step(&s, (NAME_real)y, (NAME_real)r);
        if (!finite(u)) { ++bad; printf("non-finite u at %ld\n", k); }
        if (u > U_MAX || u < -U_MAX) { ++bad; printf("saturation broken at %ld: %g\n", k, u); }
        if ((kind == 0 || kind == 1) && !(NAME_faults(&s) & UNAME_FAULT_NONFINITE_INPUT)) {
            ++bad; printf("NaN/Inf input without its fault bit at %ld\n", k);
        }
        if ((NAME_faults(&s) & before) != before) { ++bad; printf("fault bits not sticky at %ld\n", k); }
        if (k % 20000 == 19999) NAME_init(&s, 0.5);
    }
    /* saturated for a long stretch: the force never follows */
    NAME_init(&s, 0.5);
    for (k = 0; k < 20000; ++k) {
        (void)NAME_step(&s, 0.5, 15.0);
    }
    printf("faults %u\nactive %.17g\nbad %ld\n", NAME_faults(&s), (double)NAME_active_state(&s), bad);
    return bad != 0;
}
"""


# Each case proves something of its own: every target, precision and gain kind once, the
# Kelvin-Boltzmann (third-order) plant and the rest start; the fault replay then runs on
# every example below.
CLOSED_LOOP_CASES = [("paper-hc-p5", "c", "double"), ("paper-hc-p5", "eigen", "float"),
                     ("hc-p5-time-varying", "c", "float"), ("hc-p5-time-varying", "eigen", "double"),
                     ("kb-p5-time-varying", "c", "double"), ("kb-p5-time-varying", "eigen", "float"),
                     ("kb-p2-rest-init", "c", "float"), ("paper-el-p2", "eigen", "double")]


MISRA_CASES = ["paper-hc-p5", "hc-p5-time-varying", "paper-kb-p5", "kb-p5-time-varying", "hc-p5-delay3",
               "kb-p2-rest-init", "hc-p5-glitch-guard", "hc-p5-lifecycle"]


SCHED = EXAMPLES / "hc-p5-scheduled.yaml"


@pytest.fixture(scope="module")
def goldens_now():
    """Every example's generated files and trajectory as the tool makes them now (once for both
    golden tests)."""
    return update_goldens.expected()


def test_generated_sources_equal_the_goldens(goldens_now):
    problems = update_goldens.source_diffs(goldens_now)
    assert not problems, "\n".join(problems[:3]) + f"\n{len(problems)} files differ; if intended: " \
                                                   f"{update_goldens.UPDATE}"


def test_golden_trajectories_still_hold(goldens_now):
    want = goldens_now
    for rel, text in want.items():
        if not rel.endswith(".csv"):
            continue
        golden = np.loadtxt(update_goldens.GOLDEN / rel, delimiter=",", skiprows=1)
        now = np.loadtxt(text.splitlines()[1:], delimiter=",")
        assert golden.shape == now.shape, rel
        scale = np.max(np.abs(golden), axis=0) + 1e-300
        assert np.all(np.max(np.abs(golden - now), axis=0) <= 1e-9 * scale), \
            f"{rel} moved; if intended: {update_goldens.UPDATE}"


def test_every_example_has_its_goldens():
    for name in EXAMPLE_NAMES:
        for target, precision in update_goldens.VARIANTS:
            assert (update_goldens.GOLDEN / name / f"{target}-{precision}").is_dir(), name
        assert (update_goldens.GOLDEN / name / "trajectory.csv").is_file()


def test_a_changed_template_changes_the_golden_diff(tmp_path, monkeypatch, designs):
    shutil.copytree(ROOT / "templates", tmp_path / "templates")
    t = tmp_path / "templates" / "c" / "controller.c.j2"
    t.write_text(t.read_text().replace("return s->faults;", "return s->faults | 0u;"))
    monkeypatch.setenv("HCSYNTH_TEMPLATES", str(tmp_path / "templates"))
    problems = update_goldens.source_diffs(update_goldens.expected(["paper-hc-p5"]))
    assert len(problems) == 2  # c-double and c-float .c files
    assert all("return s->faults | 0u;" in p for p in problems)


def test_regeneration_is_byte_identical_so_the_banner_has_no_timestamp(tmp_path):
    """Two generations more than a second apart write the same bytes: nothing in the files
    depends on the time."""
    spec = EXAMPLES / "paper-kb-p5.yaml"
    for k in (1, 2):
        if k == 2:
            time.sleep(1.1)
        code, _, err = run_cli("generate", spec, "-o", tmp_path / f"g{k}", "--precision", "float")
        assert code == 0, err
    names = sorted(f.name for f in (tmp_path / "g1").iterdir())
    assert names == ["CMakeLists.txt", "paper_kb_p5.c", "paper_kb_p5.h"]
    for name in names:
        assert (tmp_path / "g1" / name).read_bytes() == (tmp_path / "g2" / name).read_bytes()
    text = (tmp_path / "g1" / "paper_kb_p5.c").read_text()
    assert "do not edit" in text and load_spec(spec).generation_sha256() in text


def test_banner_carries_the_traceability_fields(designs):
    text = render(designs["paper-hc-p5"], "c")["paper_hc_p5.h"]
    head = text.split("end of banner")[0]
    installed = importlib.metadata.version("hcsynth")
    assert installed == hcsynth.__version__
    for needle in (f"hcsynth {installed} from", "c/controller.h.j2", "paper-hc-p5.yaml", designs["paper-hc-p5"].spec.generation_sha256(),
                   "F_d = 5 N", "-5, -5 rad/s", "Qx = 1e-06, Qp = 0.01, R = 0.005", "Ts = 0.001 s",
                   "content sha256"):
        assert needle in head, needle


def test_edited_file_is_detected(designs):
    text = render(designs["paper-hc-p5"], "c")["paper_hc_p5.c"]
    assert backends.edited(text) is False
    assert backends.edited(text.replace("return s->faults;", "return 0u;")) is True
    assert backends.edited("int main(void) { return 0; }\n") is None


@pytest.mark.parametrize("compiler", ["gcc", "clang"])
@pytest.mark.parametrize("precision", ["double", "float"])
def test_c_compiles_warning_free_under_the_strict_flags(compiler, precision, designs, tmp_path):
    cc = need(GCC if compiler == "gcc" else CLANG)
    for name, d in designs.items():
        write(tmp_path, d, "c", precision)
        for opt in ("-O0", "-O2"):
            out = sh([cc, *STRICT_C, opt, "-c", f"{d.spec.name}.c", "-o", f"{d.spec.name}.o"], tmp_path)
            assert "warning" not in out, (name, out)


@pytest.mark.parametrize("precision", ["double", "float"])
def test_eigen_headers_compile_together_warning_free(precision, designs, tmp_path):
    """All example controllers in one C++17 translation unit: -Wall -Wextra -Werror, distinct names."""
    cxx = need(GXX)
    lines = ["#include <cstdio>"]
    body = []
    for d in designs.values():
        write(tmp_path, d, "eigen", precision)
        n = d.spec.name
        lines.append(f'#include "{n}.hpp"')
        body.append(f"    {{ hcsynth::{n}_controller c; c.init(0.5f); r += static_cast<double>(c.step(0.5f, 5.0f)); }}")
    src = "\n".join(lines + ["int main()", "{", "    double r = 0.0;", *body,
                             '    std::printf("%.17g\\n", r);', "    return 0;", "}"]) + "\n"
    (tmp_path / "all.cpp").write_text(src)
    sh([cxx, *STRICT_CXX, "-O2", "-isystem", eigen_include(), "all.cpp", "-o", "all"], tmp_path)
    assert math.isfinite(float(sh(["./all"], tmp_path)))


@pytest.mark.parametrize("precision", ["double", "float"])
def test_object_needs_no_library_and_has_no_globals(precision, designs, tmp_path):
    """nm: nothing undefined (no malloc, no I/O, no libm, no double math in float code), no data
    or bss (no mutable globals), every external symbol prefixed."""
    cc = need(GCC)
    for d in designs.values():
        write(tmp_path, d, "c", precision)
        n = d.spec.name
        sh([cc, *STRICT_C, "-O2", "-c", f"{n}.c", "-o", f"{n}.o"], tmp_path)
        assert sh(["nm", "-u", f"{n}.o"], tmp_path).strip() == ""
        for line in sh(["nm", f"{n}.o"], tmp_path).splitlines():
            kind, sym = line.split()[-2:]
            assert kind not in "DdBbCG", line
            if kind.isupper():
                assert sym.startswith(n + "_"), line


def test_two_controllers_link_into_one_program_and_run_side_by_side(designs, tmp_path):
    cc = need(GCC)
    a, b = designs["paper-hc-p5"], designs["paper-kb-p5"]
    for d in (a, b):
        write(tmp_path, d)
    (tmp_path / "main.c").write_text("""
#include <stdio.h>
#include "paper_hc_p5.h"
#include "paper_kb_p5.h"
int main(void)
{
    paper_hc_p5_state h;
    paper_kb_p5_state k;
    int i;
    paper_hc_p5_init(&h, 0.5);
    paper_kb_p5_init(&k, 0.5);
    for (i = 0; i < 100; ++i) {
        double y = 0.5 + 0.01 * i;
        printf("%.17g %.17g\\n", paper_hc_p5_step(&h, y, 5.0), paper_kb_p5_step(&k, y, 5.0));
    }
    return 0;
}
""")
    sh([cc, *STRICT_C, "-O2", "main.c", "paper_hc_p5.c", "paper_kb_p5.c", "-o", "two"], tmp_path)
    rows = np.array([list(map(float, r.split())) for r in sh(["./two"], tmp_path).splitlines()])
    ra, rb = reference(a), reference(b)
    ra.init(0.5)
    rb.init(0.5)
    want = np.array([[ra.step(0.5 + 0.01 * i, 5.0), rb.step(0.5 + 0.01 * i, 5.0)] for i in range(100)])
    assert np.array_equal(rows, want)


@pytest.mark.parametrize("example,precision", [("paper-hc-p5", "double"), ("paper-kb-p5", "float"),
                                               ("hc-p5-time-varying", "double"),
                                               ("kb-p5-time-varying", "float")])
def test_fuzz_under_address_and_undefined_behaviour_sanitizers(example, precision, designs, tmp_path):
    cc = need(GCC)
    d = designs[example]
    n = d.spec.name
    write(tmp_path, d, "c", precision)
    umax = d.spec.limits.u_max
    (tmp_path / "fuzz.c").write_text(FUZZ.replace("UNAME", n.upper()).replace("NAME", n).replace("U_MAX", repr(umax)))
    san = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-g", "-O1"]
    sh([cc, "-std=c99", *san, "fuzz.c", f"{n}.c", "-o", "fuzz"], tmp_path)
    p = subprocess.run(["./fuzz"], cwd=tmp_path, capture_output=True, text=True,
                       env=dict(os.environ, ASAN_OPTIONS="detect_leaks=1:abort_on_error=0",
                                UBSAN_OPTIONS="print_stacktrace=1"))
    assert p.returncode == 0 and "runtime error" not in p.stderr and "ERROR" not in p.stderr, p.stdout + p.stderr
    out = dict(line.split(" ", 1) for line in p.stdout.splitlines())
    assert out["bad"] == "0"
    # the saturated stretch: same bits and the same bounded active state as the Python reference
    ref = reference(d, precision)
    ref.init(0.5)
    for _ in range(20000):
        ref.step(0.5, 15.0)
    assert int(out["faults"]) == ref.faults and ref.faults & FAULT["SATURATED"]
    assert float(out["active"]) == pytest.approx(ref.active_state, rel=1e-5, abs=1e-6)
    assert abs(ref.active_state) < 10 * umax  # no windup: bounded by the saturated command


@pytest.mark.parametrize("name,target,precision", CLOSED_LOOP_CASES)
def test_compiled_controllers_equal_the_reference_to_the_last_bit(name, target, precision, designs):
    """Both printed targets evaluate the model's program in its order: max |du| = 0."""
    for c in verify(designs[name], (target,), precision):
        assert c.ok and c.faults_equal and c.all_finite, c
        assert c.steps >= 6000
        assert c.max_abs_diff == 0.0, c


@pytest.mark.parametrize("precision", ["double", "float"])
def test_fault_replay_is_bit_identical_on_every_example(precision, designs, tmp_path):
    """Random, huge, NaN and Inf inputs and re-inits: the same commands, active states and
    fault bits, sample by sample, as the Python reference, for every example's C."""
    for name, d in designs.items():
        model = lower(d, precision)
        work = tmp_path / name
        work.mkdir()
        ctl = CompiledController(build_shared(model, "c", str(work)), model)
        y0, pairs = fault_inputs(d, steps=4000, seed=5)
        (u0, p0, f0), (u1, p1, f1) = drive(reference(d, precision), y0, pairs), drive(ctl, y0, pairs)
        assert np.array_equal(u0, u1) and np.array_equal(f0, f1), name
        assert np.array_equal(p0, p1, equal_nan=True), name
        assert np.all(np.isfinite(u1)), name


def test_c_and_eigen_agree_with_each_other(designs, tmp_path):
    d = designs["kb-p5-time-varying"]
    y0, pairs = fault_inputs(d, steps=5000, seed=3)
    out = {}
    for target in ("c", "eigen"):
        work = tmp_path / target
        work.mkdir()
        model = lower(d, "double")
        lib = build_shared(model, target, str(work))
        out[target] = drive(CompiledController(lib, model), y0, pairs)
    assert np.array_equal(out["c"][0], out["eigen"][0])
    assert np.array_equal(out["c"][2], out["eigen"][2])


def test_float_controller_stays_near_the_double_design(designs):
    """Float rounding (delta form) moves the closed-loop force by far less than a sensor's noise."""
    from hcsynth import simulate

    for name in ("paper-hc-p5", "paper-kb-p5", "paper-el-p2"):
        d = designs[name]
        a, b = simulate(d, precision="double"), simulate(d, precision="float")
        assert np.max(np.abs(a.F - b.F)) < 1e-4


def test_the_generated_c_is_misra_c2012_clean_under_cppcheck(designs, tmp_path):
    """cppcheck's MISRA C:2012 addon: zero findings on every model kind, gain kind, delay and
    start, both precisions. The only suppressions are the interface macros' Rule 2.5 lines of
    the header's deviation record D1."""
    cppcheck = shutil.which("cppcheck")
    if cppcheck is None:
        pytest.fail("cppcheck is missing: .ci/setup installs it")
    folders = []
    for name in MISRA_CASES:
        for precision in ("double", "float"):
            f = tmp_path / f"{name}-{precision}"
            f.mkdir()
            write(f, designs[name], "c", precision)
            folders.append(f)
            h = next(f.glob("*.h")).read_text()
            assert "deviation record D1" in h and "Rule 2.5 (advisory)" in h
    from concurrent.futures import ThreadPoolExecutor

    from hcsynth.backends.misra import check_folder

    with ThreadPoolExecutor(4) as pool:  # the one way hcsynth runs the check (the dossier's too)
        found = list(pool.map(lambda f: check_folder(f, cppcheck), folders))
    for f, lines in zip(folders, found):
        assert lines == [], f"{f.name}: {lines}"
    # the suppressions are exactly the interface macros: one before each #define but the guard
    h = next(folders[0].glob("*.h")).read_text()
    lines = h.splitlines()
    marks = [i for i, line in enumerate(lines) if line.strip() == "/* cppcheck-suppress misra-c2012-2.5 */"]
    defines = [i for i, line in enumerate(lines) if line.startswith("#define") and not line.endswith("_H")]
    assert [i + 1 for i in marks] == defines and len(marks) == 4 + 5  # NX, NXA, TS, SHA256 and five fault bits
    assert not (folders[0] / next(folders[0].glob("*.c")).name).read_text().count("cppcheck-suppress")


def test_the_generated_buffer_holds_the_applied_commands_exactly():
    d = make_design(robot={"velocity_damping": 0.05, "delay_samples": 3}, limits={"u_max": 0.4})
    ctrl = reference(d)
    ctrl.init(0.5)
    applied = []
    for k in range(400):
        applied.append(ctrl.step(0.5 + 0.001 * k, 5.0))
    n = d.plant.order
    assert [ctrl.state[f"xa{n + i}"] for i in range(3)] == applied[-3:]  # saturated commands, bit for bit
    assert max(abs(u) for u in applied) == 0.4
    before = dict(ctrl.state)
    ctrl.step(float("nan"), 5.0)
    assert ctrl.state == before  # a non-finite sample leaves the buffer unchanged


@pytest.mark.parametrize("gain,precision,target", [("time_varying", "float", "c"), ("steady_state", "float", "eigen"),
                                                   ("time_varying", "double", "eigen")])
def test_delay_designs_compile_equal_to_the_reference(gain, precision, target):
    obs = {"Qx": 1e-6, "Qp": 1e-2, "R": 0.005, "gain": gain}
    d = make_design(robot={"velocity_damping": 0.05, "delay_samples": 2}, observer=obs,
                    simulation={"delay_samples": 2})
    for c in hcsynth.verify(d, (target,), precision):
        assert c.ok and c.max_abs_diff == 0.0, c


@pytest.mark.parametrize("target", ["c", "eigen"])
@pytest.mark.parametrize("precision", ["double", "float"])
def test_the_compiled_scheduled_controller_equals_the_reference_bit_for_bit(target, precision):
    code, out, err = run_cli("verify", SCHED, "--target", target, "--precision", precision, "--json")
    assert code == 0, err
    rep = json.loads(out)
    assert rep["ok"] and all(c["max_abs_diff"] == 0.0 and c["faults_equal"] for c in rep["comparisons"])


@pytest.mark.parametrize("target", ["c", "eigen"])
def test_the_compiled_state_is_sized_by_the_generated_code(tmp_path, target):
    """A time-varying design with 30 samples of delay has a state over 4096 bytes (the harness's
    old fixed buffer: heap corruption); the generated code exports its size and the harness
    allocates exactly that, and the compiled step equals the Python reference."""
    from conftest import make_spec
    from hcsynth.backends.build import CompiledController, build_shared

    spec = make_spec(robot={"velocity_damping": 0.05, "delay_samples": 30},
                     observer={"Qx": 1e-6, "Qp": 1e-2, "R": 0.005, "gain": "time_varying", "P0": 1.0})
    model = lower(design(spec), "double")
    # -O0: the large straight-line step compiles in a fraction of -O2's time; the sizes are the same
    ctl = CompiledController(build_shared(model, target, str(tmp_path), flags=("-O0",)), model)
    S = 2 + 30 + 1  # augmented states
    assert ctl.state_size >= 8 * (S + S * (S + 1) // 2 + S + 1) > 4096
    ref = PythonController(model)
    for c in (ctl, ref):
        c.init(0.5)
    for k in range(300):
        y = 0.5 + 0.01 * math.sin(0.1 * k)
        assert ctl.step(y, 5.0) == ref.step(y, 5.0)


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
