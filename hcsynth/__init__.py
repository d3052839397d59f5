"""hcsynth: Hunt-Crossley force-controller synthesis for robot-tissue contact.

A YAML (or dict) description of a contact task becomes a verified, embeddable C
force controller. The pipeline, one package a stage (docs/layout.md):

    spec -> physics (laws, equilibrium, linearization, axis) -> control (plant, ZOH,
    gains, AOB, margins) -> lower (one ControllerModel) -> backends (python, c, eigen)
    -> sim (closed loops, metrics) -> verify

The Python API (docs/api.md):

>>> import hcsynth
>>> spec = hcsynth.spec_from_dict({
...     "name": "hc_p5", "sample_time": 0.001, "robot": {"velocity_damping": 0.05},
...     "contact": {"model": "hunt_crossley", "K": 2000.0, "lambda": 40000.0, "beta": 1.23},
...     "operating_point": {"force": 5.0}, "design": {"poles": [-5.0, -5.0]},
...     "observer": {"Qx": 1e-6, "Qp": 1e-2, "R": 0.005}})
>>> d = hcsynth.design(spec)
>>> round(d.margins.phase_margin_deg, 2)
62.98

Functions: :func:`load_spec`, :func:`spec_from_dict`, :func:`parse_spec`,
:meth:`Spec.replace`, :func:`design`, :meth:`Design.to_control`, :func:`lower`,
:func:`simulate`, :func:`metrics`, :func:`generate`, :func:`verify`, :func:`robustness`,
:func:`certify` (of a design: ``certify(design(spec))``), :func:`tune`. Errors derive
from :class:`HcsynthError`; bad input raises :class:`SpecError` (the CLI's exit 2).
"""

from .version import __version__  # noqa: E402
from . import backends  # noqa: E402
from .analysis.certify import Certificate, as_json as certificate_json, certify  # noqa: E402
from .control.design import Design, design  # noqa: E402
from .errors import DesignError, HcsynthError, SpecError, VerificationError  # noqa: E402
from .lower.model import ControllerModel, lower  # noqa: E402
from .robust.run import RobustnessResult, robustness  # noqa: E402
from .sim.metrics import metrics  # noqa: E402
from .sim.simulate import Trajectory, simulate  # noqa: E402
from .spec import Spec, load_spec, parse_spec, spec_from_dict  # noqa: E402
from .tuning.search import TuneResult, tune  # noqa: E402
from .verify import verify  # noqa: E402


def generate(spec, out_dir: str, target: str = "c", precision: str | None = None, force: bool = False) -> list[str]:
    """Write the controller's sources for ``spec`` into ``out_dir``.

    Parameters
    ----------
    spec : Spec or Design
    out_dir : str
        The folder; written atomically, never half-written. Unless ``force``, a folder
        holding files hcsynth did not write, or generated files edited since, is refused
        (SpecError).
    target : "c" or "eigen"
    precision : "double" or "float", optional
        Default: the spec's ``codegen.precision``.

    Returns
    -------
    list of str
        The paths written.

    Examples
    --------
    >>> import tempfile, hcsynth
    >>> spec = hcsynth.load_spec("examples/paper-hc-p5.yaml")
    >>> [p.rsplit("/", 1)[1] for p in hcsynth.generate(spec, tempfile.mkdtemp() + "/hc")]
    ['CMakeLists.txt', 'paper_hc_p5.c', 'paper_hc_p5.h']
    """
    d = spec if isinstance(spec, Design) else design(spec)
    return backends.write(backends.render(lower(d, precision), target), out_dir, force=force)


__all__ = ["Certificate", "ControllerModel", "Design", "DesignError", "HcsynthError", "RobustnessResult", "Spec",
           "SpecError", "Trajectory", "TuneResult", "VerificationError", "__version__", "certificate_json", "certify",
           "design", "generate", "load_spec", "lower", "metrics", "parse_spec", "robustness", "simulate",
           "spec_from_dict", "tune", "verify"]
