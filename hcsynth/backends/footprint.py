"""The footprint of a generated C controller on a toolchain: flash and RAM, measured from the
object the compiler makes (binutils' size, -fstack-usage, the state struct's sizeof read with nm).

One definition for every consumer: the dossier (``hcsynth report``), firmware/run.py's table of
every example on the Cortex-M4, the benchmarks.

- flash = .text + .rodata + .data of the controller's object;
- RAM = the caller's state struct + .data + .bss + the deepest stack frame (-fstack-usage).
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

from . import render
from .toolchain import STRICT_C, c_compiler

#: the Cortex-M4F of firmware/ (single-precision FPU, hard float)
M4 = {"cc": "arm-none-eabi-gcc", "flags": ("-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"),
      "size": "arm-none-eabi-size", "nm": "arm-none-eabi-nm"}


def host_tool() -> dict:
    """The host's compiler (hcsynth.backends.toolchain: CC, else gcc or cc) with binutils."""
    cc = c_compiler()
    return {"cc": cc[0], "flags": tuple(cc[1:]), "size": "size", "nm": "nm"}


def run_tool(cmd, cwd) -> str:
    """Run a build or binutils command: its output (stdout, then stderr); RuntimeError on failure."""
    p = subprocess.run([str(c) for c in cmd], cwd=cwd, capture_output=True, text=True, timeout=600)
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))}\n{p.stdout}\n{p.stderr}")
    return p.stdout + p.stderr


def missing(tool: dict) -> list[str]:
    """The programs of ``tool`` (M4 or HOST) this machine lacks."""
    return [t for t in (tool["cc"], tool["size"], tool["nm"]) if shutil.which(t) is None]


def state_size(work: Path, name: str, tool: dict) -> int:
    """sizeof(NAME_state) for that compiler: the size of a probe object, read with nm -S."""
    (work / "probe.c").write_text(f'#include "{name}.h"\nunsigned char {name}_probe[sizeof({name}_state)];\n')
    run_tool([tool["cc"], *tool["flags"], "-c", "probe.c", "-o", "probe.o"], work)
    for line in run_tool([tool["nm"], "-S", "probe.o"], work).splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[3] == f"{name}_probe":
            return int(parts[1], 16)
    raise RuntimeError(f"{name}_probe not found in the probe object")


def footprint(model, tool: dict, opts=("-Os", "-O2")) -> dict:
    """{"name", "state_bytes", opt: {"flash", "ram", "stack", "text", "rodata"}} of ``model``'s C on
    ``tool`` at each optimization level of ``opts``."""
    name = model.name
    with tempfile.TemporaryDirectory(prefix="hcsynth-footprint-") as tmp:
        work = Path(tmp)
        for fname, text in render(model, "c").items():
            (work / fname).write_text(text)
        state = state_size(work, name, tool)
        out = {"name": name, "state_bytes": state}
        for opt in opts:
            run_tool([tool["cc"], *STRICT_C, *tool["flags"], opt, "-fstack-usage", "-c", f"{name}.c", "-o", f"{name}.o"],
                 work)
            sec: dict = {}
            for line in run_tool([tool["size"], "-A", f"{name}.o"], work).splitlines():
                parts = line.split()
                if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
                    key = parts[0].split(".")[1]
                    sec[key] = sec.get(key, 0) + int(parts[1])
            stack = max((int(ln.split("\t")[1]) for ln in (work / f"{name}.su").read_text().splitlines()), default=0)
            flash = sec.get("text", 0) + sec.get("rodata", 0) + sec.get("data", 0)
            out[opt] = {"flash": flash, "ram": state + sec.get("data", 0) + sec.get("bss", 0) + stack,
                        "stack": stack, "text": sec.get("text", 0), "rodata": sec.get("rodata", 0)}
    return out
