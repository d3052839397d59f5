"""The C99 backend: ``<name>.h``, ``<name>.c`` and a CMakeLists.txt (templates/c/)."""

from __future__ import annotations

from ...lower.lifecycle import MODES
from ..cfamily import Storage, step_context
from ..toolchain import STRICT_C, c_compiler, run


class CTarget:
    name = "c"
    description = "C99"

    def files(self, name: str) -> list[tuple[str, str]]:
        """(output file, template) pairs."""
        return [(f"{name}.h", "c/controller.h.j2"), (f"{name}.c", "c/controller.c.j2"),
                ("CMakeLists.txt", "c/CMakeLists.txt.j2")]

    def build_shared(self, model, workdir: str, lib: str, compiler: str | None, flags: tuple[str, ...]) -> None:
        """Compile the rendered files in ``workdir`` into the shared library ``lib`` (strict C99)."""
        cc = [compiler] if compiler else c_compiler()
        name = model.name
        run([*cc, *STRICT_C, *flags, "-fPIC", "-c", f"{name}.c", "-o", f"{name}.o"], cwd=workdir)
        run([*cc, "-shared", f"{name}.o", "-o", lib], cwd=workdir)

    def context(self, model) -> dict:
        prefix = model.name
        lv = Storage(real=f"{prefix}_real", finite=f"{prefix}_finite", faults="s->faults", u="s->u",
                     xa=lambda i: f"s->xa[{i}]", P=lambda k: f"s->P[{k}]", K=lambda i: f"s->K[{i}]",
                     rf=lambda i: f"s->rf[{i}]", gain_frozen="s->gain_frozen", nxa=f"{prefix.upper()}_NXA",
                     bit={f.name: f"{prefix.upper()}_FAULT_{f.name}" for f in model.faults},
                     life=lambda f: f"s->{f}", mode={m.name: f"{prefix.upper()}_MODE_{m.name}" for m in MODES},
                     engage=lambda un: f"{prefix}_engage_state(s, y, {un});")
        cmake = {"cmake_target": f"{prefix}_c_{model.numeric.name}",
                 "cmake_alias": model.numeric.name == model.design.spec.precision}
        return common_context(model) | cmake | step_context(model, lv)


def common_context(model) -> dict:
    """What every C-family template needs besides the step: names, sizes, constants."""
    lit = model.numeric.literal
    return {
        "prefix": model.name,
        "PREFIX": model.name.upper(),
        "real": model.numeric.c_type,
        "precision": model.numeric.name,
        "n": model.order,
        "time_varying": model.time_varying,
        "u_max": None if model.u_max is None else lit(model.u_max),
        "force_max": None if model.force_max is None else lit(model.force_max),
        "force_valid_max": None if model.force_valid_max is None else lit(model.force_valid_max),
        "zero": lit(0.0),
        "ts": lit(model.sample_time),
        "sha256": model.spec_sha256,
        "faults": [(f.name, f.bit, f.text) for f in model.faults],
    }
