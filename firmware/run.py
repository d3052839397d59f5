#!/usr/bin/env python3
"""Build a generated float controller for a Cortex-M4F and run the paper's closed loop on
QEMU's emulated mps2-an386 board; compare with the Python reference.

    python firmware/run.py examples/paper-hc-p5.yaml [-O2]
    python firmware/run.py --footprint      # flash and RAM of every example, markdown

Every contact law runs: the tissue's force is printed as C by CasADi from the one
definition of the law. Needs Debian's gcc-arm-none-eabi, libnewlib-arm-none-eabi and
qemu-system-arm.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

from hcsynth import backends, design, load_spec, lower, simulate  # noqa: E402
from hcsynth.backends.footprint import M4, footprint as footprint_on, run_tool as run  # noqa: E402
from hcsynth.backends.toolchain import STRICT_C  # noqa: E402
from hcsynth.backends.python import PythonController  # noqa: E402
from hcsynth.physics.axis import strain_input, surface_input, transition  # noqa: E402
from hcsynth.physics.laws import strain_function, tissue_force_function  # noqa: E402
from hcsynth.sim.simulate import Tissue  # noqa: E402

CPU = ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"]
ARM_GCC = "arm-none-eabi-gcc"
QEMU = "qemu-system-arm"
TIMING_STEPS = 1000
INSTRUCTIONS_PER_TICK = 40  # 25 MHz SysTick, 1 ns per instruction under -icount shift=0


def float_model(spec_path: str):
    """The spec's controller lowered to float (the spec itself, and its hash, unchanged)."""
    return lower(design(load_spec(spec_path)), "float")


def plant_sources(d) -> dict[str, str]:
    """The spec's simulation block for the test program: plant.h (the axis transition, the
    reference, the start) and tissue.c, the tissue's force printed by CasADi from the one
    definition of the law (hcsynth.physics.laws.tissue_force)."""
    sim = d.spec.simulation
    tis = sim.tissue
    ts = d.sample_time
    kv = sim.true_velocity_damping(d.spec.velocity_damping)
    E, e = transition(tis, kv, ts)
    strain = strain_input(tis, ts)  # a strain law (qlv): its input to the force state after each step
    s0 = Tissue(tis, kv, ts).start_state(sim)
    ns = len(s0)
    steps = int(round(sim.duration / ts))
    vals = {"STEPS": steps, "TIMING_STEPS": TIMING_STEPS, "SURFACE": int(sim.surface.moving), "NS": ns, "TS": ts,
            "STEP_TIME": sim.reference.step_time, "R_INITIAL": sim.reference.initial,
            "R_FINAL": sim.reference.final, "LAG": int(bool(tis.lag)), "DELAY": sim.delay_samples,
            "ROBOT_GAIN": sim.robot_gain, "SENSOR_BIAS": sim.sensor_bias, "STRAIN": int(strain is not None),
            "STRAIN_A0": float(strain.a0) if strain else 0.0, "STRAIN_A1": float(strain.a1) if strain else 0.0}
    if sim.noise_std > 0:
        raise ValueError("the firmware closed loop runs without sensor noise (simulation.noise_std: 0)")
    lines = ["/* written by firmware/run.py: the plant of the spec's simulation block */"]
    for k, v in vals.items():
        lines.append(f"#define {k} {v!r}" if isinstance(v, int) else f"#define {k} {float(v)!r}")
    row = lambda a: "{" + ", ".join(repr(float(v)) for v in a) + "}"  # noqa: E731
    lines.append(f"static const double plant_E[NS][NS] = {{{', '.join(row(r) for r in E)}}};")
    lines.append(f"static const double plant_e[NS] = {row(e)};")
    lines.append(f"static const double plant_s0[NS] = {row(s0)};")
    if sim.surface.moving:  # hcsynth.physics.surface at every sample and the end of the last: position, velocity
        xs, vs = sim.surface.samples(steps + 1, ts)
        lines.append("static const double plant_surface[STEPS + 1][2] = {"
                     + ", ".join(row((a, b)) for a, b in zip(xs, vs)) + "};")
    else:
        lines.append("static const double plant_surface[2][2] = {{0.0, 0.0}, {0.0, 0.0}};")
    lag_surface = surface_input(tis, ts) if sim.surface.moving else None  # Kelvin-Boltzmann's force state
    lines.append(f"#define SURF_A0 {float(lag_surface.a0) if lag_surface else 0.0!r}")
    lines.append(f"#define SURF_A1 {float(lag_surface.a1) if lag_surface else 0.0!r}")
    lines.append(f"#define LAG_SURFACE {int(lag_surface is not None)}")
    lines.append("int tissue_force(const double **arg, double **res, long int *iw, double *w, int mem);")
    lines.append("int tissue_strain(const double **arg, double **res, long int *iw, double *w, int mem);")
    with tempfile.TemporaryDirectory(prefix="hcsynth-tissue-") as tmp:
        cg = ca.CodeGenerator("tissue.c", {"casadi_real": "double", "casadi_int": "long int"})
        cg.add(tissue_force_function(tis))
        cg.add(strain_function(tis))
        cg.generate(tmp + "/")
        tissue = Path(tmp, "tissue.c").read_text()
    return {"plant.h": "\n".join(lines) + "\n", "tissue.c": tissue}


def build(model, work: Path, opt: str = "-Os") -> Path:
    """Cross-compile the controller (strict flags) and the test program; return the ELF."""
    name = model.name
    for fname, text in backends.render(model, "c").items():
        (work / fname).write_text(text)
    for fname, text in plant_sources(model.design).items():
        (work / fname).write_text(text)
    run([ARM_GCC, *STRICT_C, *CPU, opt, "-c", f"{name}.c", "-o", f"{name}.o"], work)
    common = [*CPU, "-O2", "-std=c99", "-ffunction-sections", f"-I{work}", f"-I{HERE}"]
    run([ARM_GCC, *common, "-c", str(HERE / "startup.c"), "-o", "startup.o"], work)
    run([ARM_GCC, *common, "-c", "tissue.c", "-o", "tissue.o"], work)
    run([ARM_GCC, *common, f"-DCONTROLLER={name}", f'-DCONTROLLER_HEADER="{name}.h"', "-c",
         str(HERE / "closed_loop.c"), "-o", "closed_loop.o"], work)
    elf = work / "closed_loop.elf"
    run([ARM_GCC, *CPU, "-nostartfiles", "--specs=nano.specs", "--specs=nosys.specs", "-T", str(HERE / "mps2_an386.ld"),
         "startup.o", "closed_loop.o", "tissue.o", f"{name}.o", "-lm", "-o", str(elf)], work)
    return elf


def emulate(elf: Path) -> str:
    """Run the ELF on QEMU's mps2-an386; the semihosting output (a file chardev) is returned."""
    out = elf.with_suffix(".out")
    cmd = [QEMU, "-machine", "mps2-an386", "-cpu", "cortex-m4", "-nographic", "-monitor", "none", "-serial", "none",
           "-chardev", f"file,id=semihost,path={out}", "-semihosting-config",
           "enable=on,target=native,chardev=semihost", "-icount", "shift=0,align=off,sleep=off", "-kernel", str(elf)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600, stdin=subprocess.DEVNULL)
    if p.returncode != 0:
        raise RuntimeError(f"qemu exited {p.returncode}: {p.stderr.strip()[:300]} {out.read_text()[-200:]}")
    return out.read_text()


def parse(out: str):
    F, u, ticks = [], [], None
    for line in out.splitlines():
        if line.startswith("ticks "):
            empty, loop, steps = (int(v, 16) for v in line.split()[1:])
            ticks = (empty, loop, steps)
            continue
        fb, ub = line.split()
        F.append(np.frombuffer(bytes.fromhex(fb), dtype=">f8")[0])
        u.append(np.frombuffer(bytes.fromhex(ub), dtype=">f4")[0])
    return np.array(F, dtype=float), np.array(u, dtype=float), ticks


def compare(spec_path: str, opt: str = "-Os") -> dict:
    """Build, emulate and compare one example; the numbers of the report."""
    model = float_model(spec_path)
    ref = simulate(model.design, controller=PythonController(model))
    with tempfile.TemporaryDirectory(prefix="hcsynth-m4-") as tmp:
        work = Path(tmp)
        elf = build(model, work, opt)
        F, u, ticks = parse(emulate(elf))
        size = run(["arm-none-eabi-size", "-A", f"{model.name}.o"], work)
    n = min(len(F), len(ref.F))
    empty, loop, steps = ticks
    return {
        "name": model.name, "samples": len(F), "expected_samples": len(ref.F), "spec_sha256": model.spec_sha256,
        "max_abs_force_diff_n": float(np.max(np.abs(F[:n] - ref.F[:n]))),
        "max_rel_command_diff": float(np.max(np.abs(u[:n] - ref.u[:n])) / np.max(np.abs(ref.u))),
        "identical_commands": int(np.sum(u[:n] == ref.u[:n].astype(np.float32))),
        "emulated_instructions_per_step": (loop - empty) * INSTRUCTIONS_PER_TICK / steps,
        "object_size": size,
    }


def footprint(spec_path: str) -> dict:
    """Flash (.text + .rodata + .data) and RAM (state struct + .data + .bss + stack of the step)
    of a float controller on the Cortex-M4, at -Os and -O2 (hcsynth.backends.footprint)."""
    return footprint_on(float_model(spec_path), M4)


def footprint_markdown(paths) -> str:
    rows = ["| controller (float) | flash -Os | RAM -Os | flash -O2 | RAM -O2 | of which: state struct, stack -Os | "
            "emulated instructions per step -Os |",
            "|---|---:|---:|---:|---:|---:|---:|"]
    for path in paths:
        f = footprint(str(path))
        try:
            steps = f"{compare(str(path), '-Os')['emulated_instructions_per_step']:.1f}"
        except ValueError:  # a spec the closed-loop program cannot run (sensor noise)
            steps = "-"
        rows.append(f"| {f['name']} | {f['-Os']['flash']} | {f['-Os']['ram']} | {f['-O2']['flash']} | "
                    f"{f['-O2']['ram']} | {f['state_bytes']}, {f['-Os']['stack']} | {steps} |")
    return "\n".join(rows)


def toolchain_missing() -> list[str]:
    return [t for t in (ARM_GCC, QEMU, "arm-none-eabi-size", "arm-none-eabi-nm") if shutil.which(t) is None]


if __name__ == "__main__":
    if "--footprint" in sys.argv:
        print(footprint_markdown(sorted((ROOT / "examples").glob("*.yaml"))))
        sys.exit(0)
    opt = "-O2" if "-O2" in sys.argv else "-Os"
    for path in [a for a in sys.argv[1:] if not a.startswith("-")]:
        r = compare(path, opt)
        print(f"{path}: {r['samples']} samples on the emulated Cortex-M4; max |F - F_ref| = "
              f"{r['max_abs_force_diff_n']:.2e} N, max |u - u_ref| = {r['max_rel_command_diff']:.2e} of the "
              f"command range, {r['identical_commands']} of {r['samples']} commands bit-identical; "
              f"{r['emulated_instructions_per_step']:.1f} emulated instructions per step ({opt}, QEMU -icount, "
              f"not cycles of a real chip)")
