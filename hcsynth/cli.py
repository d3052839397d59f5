"""The command line: parses arguments, calls the pipeline, prints. No numerics here."""

from __future__ import annotations

import argparse
import io
import json
import os
import sys

from . import __version__
from .errors import HcsynthError, SpecError, VerificationError

EXAMPLE = "examples/paper-hc-p5.yaml"


class _Parser(argparse.ArgumentParser):
    """argparse that reports a bad argument on one line, exit code 2."""

    def error(self, message):  # noqa: D401 - argparse API
        raise SpecError("<arguments>", self.prog, message, f"see '{self.prog} --help'")


def _load(path):
    from .design import design
    from .spec import load_spec

    return design(load_spec(path))


def cmd_design(a) -> int:
    from . import report

    d = _load(a.spec)
    for w in report.warnings_for(d):
        print(w, file=sys.stderr)
    if a.plot:
        from .plots import design_plot

        design_plot(a.plot, d)
    if a.json:
        print(json.dumps(report.design_json(d), indent=2))
    else:
        print(report.design_text(d))
    return 0


def cmd_simulate(a) -> int:
    from . import report
    from .simulate import metrics, simulate

    d = _load(a.spec)
    for w in report.warnings_for(d):
        print(w, file=sys.stderr)
    tr = simulate(d)
    m = metrics(tr, d.spec.simulation.reference)
    if a.csv:
        from .files import write_text

        buf = io.StringIO()
        buf.write("t,r,F,u\n")
        for row in zip(tr.t, tr.r, tr.F, tr.u):
            buf.write(",".join(repr(float(v)) for v in row) + "\n")
        write_text(a.csv, buf.getvalue())
    if a.plot:
        from .plots import simulation_plot

        simulation_plot(a.plot, d, tr, d.spec.simulation.tissue)
    if a.json:
        print(json.dumps(m, indent=2))
    else:
        print(report.simulate_text(d, m, d.spec.simulation.tissue))
    return 0


def cmd_generate(a) -> int:
    from . import codegen, report
    from .spec import load_spec
    from .design import design

    d = design(load_spec(a.spec))
    for w in report.warnings_for(d, generating=True):
        print(w, file=sys.stderr)
    files = codegen.render(d, a.target, a.precision)
    for path in codegen.write(files, a.output, force=a.force):
        print(path)
    return 0


def cmd_verify(a) -> int:
    from .progress import Progress
    from .verify import verify

    d = _load(a.spec)
    targets = ("c", "eigen") if a.target == "all" else (a.target,)
    results = verify(d, targets, a.precision, progress=Progress(a.quiet))
    print(f"{d.spec.name}: compiled controller against the Python reference")
    print(f"  {'target':<7} {'precision':<9} {'case':<26} {'steps':>6} {'max |du|':>10} {'rel. range':>10} "
          f"{'tolerance':>9}  faults  verdict")
    for c in results:
        print(f"  {c.target:<7} {c.precision:<9} {c.case:<26} {c.steps:>6} {c.max_abs_diff:>10.3g} "
              f"{c.max_rel_diff:>10.3g} {c.tolerance:>9.0e}  {'equal' if c.faults_equal else 'DIFFER':<6}  "
              f"{'ok' if c.ok else 'FAIL'}")
    bad = [c for c in results if not c.ok]
    if bad:
        raise VerificationError(f"{a.spec}: {len(bad)} of {len(results)} comparisons over tolerance "
                                f"(worst {max(c.max_rel_diff for c in bad):.3g} relative)")
    return 0


def cmd_compare(a) -> int:
    from . import compare as cmp
    from .progress import Progress

    rows = cmp.compare(a.specs, progress=Progress(a.quiet))
    if a.csv:
        from .files import write_text

        write_text(a.csv, cmp.csv_text(rows))
    if a.plot:
        from .plots import compare_plot

        compare_plot(a.plot, rows)
    if a.json:
        print(json.dumps([r.as_dict() for r in rows], indent=2))
    else:
        print(cmp.table(rows))
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="hcsynth", description="Hunt-Crossley force-controller synthesis: YAML spec in, "
                                            "verified embeddable C out.",
                epilog=f"example: hcsynth design {EXAMPLE}")
    p.add_argument("--version", action="version", version=f"hcsynth {__version__}")
    sub = p.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")
    sub.required = True

    d = sub.add_parser("design", help="linearization, plant, gains, margins",
                       description="Linearize the contact at the operating force, place the poles, "
                                   "compute the active observer and the stability margins.",
                       epilog=f"example: hcsynth design {EXAMPLE} --json")
    d.add_argument("spec", help="YAML spec file")
    d.add_argument("--json", action="store_true", help="print the contract's JSON keys")
    d.add_argument("--plot", metavar="FILE.png", help="Bode plot of the loop with the margins, and the pole map")
    d.set_defaults(func=cmd_design)

    s = sub.add_parser("simulate", help="closed loop against the spec's (nonlinear) tissue",
                       description="Simulate the controller against simulation.tissue and report "
                                   "rise time, overshoot, MFE and STD.",
                       epilog=f"example: hcsynth simulate {EXAMPLE} --plot step.png")
    s.add_argument("spec", help="YAML spec file")
    s.add_argument("--json", action="store_true", help="print the metrics as JSON")
    s.add_argument("--csv", metavar="FILE", help="write the trajectory (columns t,r,F,u)")
    s.add_argument("--plot", metavar="FILE.png", help="force, command and active state against time")
    s.set_defaults(func=cmd_simulate)

    g = sub.add_parser("generate", help="write the controller's C (or C++/Eigen) sources",
                       description="Generate the embeddable controller. Writes into a temporary folder first; "
                                   "refuses a folder holding files hcsynth did not write or edited since, "
                                   "unless --force.",
                       epilog=f"example: hcsynth generate {EXAMPLE} -o build/hc_p5")
    g.add_argument("spec", help="YAML spec file")
    g.add_argument("-o", "--output", required=True, metavar="DIR", help="folder to write into")
    g.add_argument("--target", choices=("c", "eigen"), default="c", help="c (C99, default) or eigen (C++17)")
    g.add_argument("--precision", choices=("double", "float"), help="override codegen.precision")
    g.add_argument("--force", action="store_true", help="overwrite foreign or hand-edited files")
    g.set_defaults(func=cmd_generate)

    v = sub.add_parser("verify", help="compile the generated controller and compare it with the Python reference",
                       description="Generate, compile with the system compiler (strict warnings), and run the "
                                   "compiled controller in the spec's closed loop and on a replay of faults and "
                                   "random inputs. Exit 1 if any difference is over tolerance.",
                       epilog=f"example: hcsynth verify {EXAMPLE} --target all")
    v.add_argument("spec", help="YAML spec file")
    v.add_argument("--target", choices=("c", "eigen", "all"), default="c")
    v.add_argument("--precision", choices=("double", "float"), help="override codegen.precision")
    v.add_argument("--quiet", action="store_true", help="no progress on stderr")
    v.set_defaults(func=cmd_verify)

    c = sub.add_parser("compare", help="one table of metrics and margins for several specs",
                       description="Design and simulate each spec; print rise time, overshoot, MFE, STD and "
                                   "the margins side by side. The paper's comparison of HC, Kelvin-Boltzmann "
                                   "and elastic controllers: hcsynth compare examples/paper-*.yaml",
                       epilog="example: hcsynth compare examples/paper-*.yaml --plot fig11.png")
    c.add_argument("specs", nargs="+", metavar="SPEC", help="YAML spec files")
    c.add_argument("--json", action="store_true", help="print the rows as JSON")
    c.add_argument("--csv", metavar="FILE", help="write the table as CSV")
    c.add_argument("--plot", metavar="FILE.png", help="one panel per pole: force against time per spec")
    c.add_argument("--quiet", action="store_true", help="no progress on stderr")
    c.set_defaults(func=cmd_compare)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return args.func(args)
    except VerificationError as e:
        print(f"hcsynth: verification failed: {e}", file=sys.stderr)
        return 1
    except HcsynthError as e:
        print(f"hcsynth: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hcsynth: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
