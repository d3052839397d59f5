"""hcsynth/backends/build.py: the generated CMake libraries, the Cortex-M4 cross build and its
emulated closed loop."""

import pytest
import subprocess
import sys

from hcsynth import backends, design, load_spec, lower
from hcsynth.backends.toolchain import STRICT_C

from conftest import EXAMPLES, ROOT, example_paths, render

sys.path.insert(0, str(ROOT / "firmware"))
import run as firmware  # noqa: E402


CPU = firmware.CPU


NAMES = [p.stem for p in example_paths()]


def float_model(name):
    return lower(design(load_spec(EXAMPLES / f"{name}.yaml")), "float")


def sh(cmd, cwd):
    p = subprocess.run([str(c) for c in cmd], cwd=cwd, capture_output=True, text=True)
    assert p.returncode == 0, f"{' '.join(map(str, cmd))}\n{p.stdout}\n{p.stderr}"
    return p.stdout + p.stderr


def cmake_project(tmp_path, d, target="c", precision=None):
    ctl = tmp_path / "controller"
    backends.write(render(d, target, precision), str(ctl))
    app = tmp_path / "app"
    app.mkdir()
    if target == "c":
        (app / "main.c").write_text(f'#include "{d.spec.name}.h"\nint main(void)\n{{\n    {d.spec.name}_state s;\n'
                                    f"    {d.spec.name}_init(&s, 0.5f);\n    return {d.spec.name}_step(&s, 0.5f, 5.0f) "
                                    "> 1e30f;\n}\n")
        lang, src = "C", "main.c"
    else:
        (app / "main.cpp").write_text(f'#include "{d.spec.name}.hpp"\nint main()\n{{\n    hcsynth::{d.spec.name}_controller c;\n'
                                      f"    c.init(0.5);\n    return c.step(0.5, 5.0) > 1e30;\n}}\n")
        lang, src = "CXX", "main.cpp"
    link = d.spec.name if target == "c" and precision in (None, d.spec.precision) else \
        f"{d.spec.name}_{target}_{precision or d.spec.precision}"
    (app / "CMakeLists.txt").write_text(f"cmake_minimum_required(VERSION 3.13)\nproject(app LANGUAGES {lang})\n"
                                        f"add_subdirectory(../controller controller)\nadd_executable(app {src})\n"
                                        f"target_link_libraries(app PRIVATE {link})\n")
    return app


@pytest.mark.parametrize("opt", ["-Os", "-O2"])
def test_every_float_controller_cross_builds_warning_free_and_needs_no_library(opt, tmp_path):
    for name in NAMES:
        model = float_model(name)
        n = model.name
        for fname, text in backends.render(model, "c").items():
            (tmp_path / fname).write_text(text)
        out = sh(["arm-none-eabi-gcc", *STRICT_C, *CPU, opt, "-c", f"{n}.c", "-o", f"{n}.o"], tmp_path)
        assert "warning" not in out
        assert sh(["arm-none-eabi-nm", "-u", f"{n}.o"], tmp_path).strip() == "", name  # no libc, no libm
        # single-precision FPU instructions only: no double arithmetic helpers, no vcvt to double
        dis = sh(["arm-none-eabi-objdump", "-d", f"{n}.o"], tmp_path)
        assert ".f64" not in dis and "__aeabi_d" not in dis, name


@pytest.mark.parametrize("name", NAMES)
def test_closed_loop_on_an_emulated_cortex_m4_is_bit_identical_to_the_reference(name):
    """Every command of the emulated Cortex-M4 equals the Python float reference's to the bit.
    The simulated tissue (printed from the same law) agrees to the last bits of newlib's pow
    against glibc's."""
    r = firmware.compare(str(EXAMPLES / f"{name}.yaml"))
    assert r["samples"] == r["expected_samples"]
    assert r["identical_commands"] == r["samples"], r
    assert r["max_abs_force_diff_n"] <= 1e-13, r
    assert r["spec_sha256"] == load_spec(EXAMPLES / f"{name}.yaml").generation_sha256()
    assert 20 < r["emulated_instructions_per_step"] < 2000


def test_generated_cmake_library_builds_and_runs_on_the_host(tmp_path):
    d = design(load_spec(EXAMPLES / "paper-hc-p5.yaml"))
    app = cmake_project(tmp_path, d)
    sh(["cmake", "-S", app, "-B", tmp_path / "build"], tmp_path)
    sh(["cmake", "--build", tmp_path / "build"], tmp_path)
    assert subprocess.run([tmp_path / "build" / "app"]).returncode == 0


def test_generated_cmake_library_cross_builds_for_the_cortex_m4(tmp_path):
    d = design(load_spec(EXAMPLES / "paper-hc-p5.yaml"))
    app = cmake_project(tmp_path, d, precision="float")
    sh(["cmake", "-S", app, "-B", tmp_path / "build", f"-DCMAKE_TOOLCHAIN_FILE={ROOT / 'firmware' / 'arm-none-eabi.cmake'}"],
       tmp_path)
    sh(["cmake", "--build", tmp_path / "build"], tmp_path)
    lib = next((tmp_path / "build" / "controller").glob("lib*.a"))
    assert "ARM" in sh(["arm-none-eabi-readelf", "-h", lib], tmp_path)
    assert (tmp_path / "build" / "app").exists()


def test_generated_eigen_cmake_library_builds_on_the_host(tmp_path):
    d = design(load_spec(EXAMPLES / "paper-kb-p5.yaml"))
    app = cmake_project(tmp_path, d, "eigen")
    sh(["cmake", "-S", app, "-B", tmp_path / "build"], tmp_path)
    sh(["cmake", "--build", tmp_path / "build"], tmp_path)
    assert subprocess.run([tmp_path / "build" / "app"]).returncode == 0


def test_the_c_and_eigen_folders_of_one_spec_build_in_one_project(tmp_path):
    """Their CMake targets are named by target and precision: no collision (the C one in the
    spec's precision keeps the plain name as an alias)."""
    d = design(load_spec(EXAMPLES / "paper-hc-p5.yaml"))
    for target, precision in (("c", "double"), ("c", "float"), ("eigen", "double")):
        backends.write(render(d, target, precision), str(tmp_path / f"{target}_{precision}"))
    app = tmp_path / "app"
    app.mkdir()
    (app / "main.cpp").write_text('extern "C" {\n#include "paper_hc_p5.h"\n}\n#include "paper_hc_p5.hpp"\n'
                                  "int main()\n{\n    paper_hc_p5_state s;\n    hcsynth::paper_hc_p5_controller c;\n"
                                  "    paper_hc_p5_init(&s, 0.5);\n    c.init(0.5);\n"
                                  "    return paper_hc_p5_step(&s, 0.5, 5.0) != c.step(0.5, 5.0);\n}\n")
    (app / "CMakeLists.txt").write_text(
        "cmake_minimum_required(VERSION 3.13)\nproject(app LANGUAGES C CXX)\n"
        "add_subdirectory(../c_double c_double)\nadd_subdirectory(../c_float c_float)\n"
        "add_subdirectory(../eigen_double eigen_double)\nadd_executable(app main.cpp)\n"
        "target_link_libraries(app PRIVATE paper_hc_p5 paper_hc_p5_eigen_double)\n")
    sh(["cmake", "-S", app, "-B", tmp_path / "build"], tmp_path)
    sh(["cmake", "--build", tmp_path / "build"], tmp_path)
    assert subprocess.run([tmp_path / "build" / "app"]).returncode == 0  # C and Eigen: the same command
    assert (tmp_path / "build" / "c_float" / "libpaper_hc_p5_c_float.a").exists()


@pytest.mark.parametrize("name", ["paper-retreat", "paper-approach", "qlv-breathing"])
def test_the_firmware_loop_runs_a_moving_surface_and_a_free_start_bit_identically(name):
    """Issue 26, item 1: the Cortex-M4 loop reads the surface at every sample (a table written
    from hcsynth.physics.surface) and starts where the scalar simulation does."""
    r = firmware.compare(str(EXAMPLES / "motion" / f"{name}.yaml"))
    assert r["samples"] == r["expected_samples"]
    assert r["identical_commands"] == r["samples"], r
    assert r["max_abs_force_diff_n"] <= 1e-12, r
