"""A toy printed backend added through docs/extending.md, "A backend": this folder and one
registration line (``register(SingleHeaderTarget())`` below, or in
hcsynth/backends/__init__.py for a backend that ships).

``c_single`` prints the controller as one C99 header of ``static`` functions (the
"single-file library" style): the same state, the same step printed from the same
controller model by the shared macros (templates/common/step.j2), so it too equals the
Python reference to the last bit. Its build command compiles a shim that includes the
header and exports the functions ``verify`` drives.
"""

from pathlib import Path

from hcsynth.backends import register
from hcsynth.backends.c import CTarget
from hcsynth.backends.cfamily import environment
from hcsynth.backends.toolchain import STRICT_C, c_compiler, run

HERE = Path(__file__).resolve().parent


class SingleHeaderTarget:
    name = "c_single"
    description = "one C99 header"
    template_folder = HERE / "templates"

    def files(self, name: str) -> list[tuple[str, str]]:
        return [(f"{name}_single.h", "c_single/controller_single.h.j2")]

    def context(self, model) -> dict:
        return CTarget().context(model)  # the C target's storage and step: only the file layout differs

    def build_shared(self, model, workdir: str, lib: str, compiler, flags) -> None:
        name = model.name
        shim = environment(self.template_folder).get_template("c_single/shim.c.j2").render(prefix=name)
        Path(workdir, f"{name}_shim.c").write_text(shim)
        cc = [compiler] if compiler else c_compiler()
        run([*cc, *STRICT_C, *flags, "-fPIC", "-shared", f"{name}_shim.c", "-o", lib], cwd=workdir)


register(SingleHeaderTarget())
