"""hcsynth/backends/footprint.py: the state struct's size against the compiled library's own
sizeof and the struct's layout; flash and RAM against the object's sections."""

from __future__ import annotations

import shutil

import pytest

from hcsynth import design, load_spec, lower
from hcsynth.backends.build import CompiledController, build_shared
from hcsynth.backends.footprint import M4, footprint, host_tool, missing

from conftest import EXAMPLES


def test_the_host_footprint_is_the_compiled_controllers_own(tmp_path):
    model = lower(design(load_spec(EXAMPLES / "paper-hc-p5.yaml")), "double")
    f = footprint(model, host_tool(), ("-O2",))
    lib = build_shared(model, "c", str(tmp_path))
    assert f["state_bytes"] == CompiledController(lib, model).state_size == 8 * (model.augmented + 1) + 8
    o2 = f["-O2"]
    assert o2["flash"] >= o2["text"] > 200 and o2["ram"] == f["state_bytes"] + o2["stack"]


@pytest.mark.parametrize("name, extra", [("paper-hc-p5", 0), ("hc-p5-lifecycle", 16)])
def test_the_m4_state_is_the_struct_of_floats(name, extra):
    """xa[m], u (floats), faults (unsigned), and with a life cycle vh, mode, count, entered."""
    if missing(M4):
        pytest.fail(f"missing {missing(M4)}: .ci/setup installs the arm toolchain")
    model = lower(design(load_spec(EXAMPLES / f"{name}.yaml")), "float")
    f = footprint(model, M4, ("-Os",))
    assert f["state_bytes"] == 4 * (model.augmented + 1) + 4 + extra
    assert f["-Os"]["rodata"] == 0 and f["-Os"]["flash"] == f["-Os"]["text"]  # constants in the instructions
    assert shutil.which("arm-none-eabi-size")
