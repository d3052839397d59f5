"""The C++17/Eigen backend: a header-only class over fixed-size Eigen types
(templates/eigen/). Its step prints the same program as the C target, so it too equals
the Python reference to the last bit."""

from __future__ import annotations

from pathlib import Path

from ...lower.lifecycle import MODES
from ..c import common_context
from ..cfamily import Storage, environment, step_context
from ..toolchain import STRICT_CXX, cxx_compiler, eigen_include, run


class EigenTarget:
    name = "eigen"
    description = "C++17"

    def files(self, name: str) -> list[tuple[str, str]]:
        return [(f"{name}.hpp", "eigen/controller.hpp.j2"), ("CMakeLists.txt", "eigen/CMakeLists.txt.j2")]

    def build_shared(self, model, workdir: str, lib: str, compiler: str | None, flags: tuple[str, ...]) -> None:
        """The header behind a C shim (templates/eigen/shim.cpp.j2) as the shared library ``lib``."""
        name = model.name
        Path(workdir, f"{name}_shim.cpp").write_text(environment().get_template("eigen/shim.cpp.j2").render(prefix=name, life=model.lifecycle is not None))
        cxx = [compiler] if compiler else cxx_compiler()
        run([*cxx, *STRICT_CXX, *flags, "-fPIC", "-shared", "-fvisibility=hidden", "-fvisibility-inlines-hidden",
             "-isystem", eigen_include(), f"{name}_shim.cpp", "-o", lib], cwd=workdir)

    def context(self, model) -> dict:
        lv = Storage(real="Real", finite="finite", faults="faults_", u="u_", xa=lambda i: f"xa_({i})",
                     P=lambda k: f"P_({k})", K=lambda i: f"K_({i})", rf=lambda i: f"rf_({i})",
                     gain_frozen="gain_frozen_", nxa="NXA", bit={f.name: f"FAULT_{f.name}" for f in model.faults},
                     life=lambda f: f"{f}_", mode={m.name: f"MODE_{m.name}" for m in MODES},
                     engage=lambda un: f"engage_state(y, {un});")
        cmake = {"cmake_target": f"{model.name}_eigen_{model.numeric.name}", "cmake_alias": False}
        return common_context(model) | cmake | step_context(model, lv)
