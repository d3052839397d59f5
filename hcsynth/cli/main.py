"""The commands of `hcsynth` and their argument parser."""

from __future__ import annotations

import argparse
import io
import json
import os
import re
import sys

from ..version import __version__
from ..numerics import finite_or_none
from ..errors import HcsynthError, RequirementError, SpecError, VerificationError

EXAMPLE = "examples/paper-hc-p5.yaml"
FORMAT_VERSION = 3  # of every --json document (docs/api.md)


class _ArgumentParser(argparse.ArgumentParser):
    """argparse that reports a bad argument on one line, exit code 2."""

    def error(self, message):  # noqa: D401 - argparse API
        raise SpecError("<arguments>", self.prog, message, f"see '{self.prog} --help'")


def _finite_json(obj):
    """JSON has no Infinity or NaN: a non-finite number is written as null."""
    if isinstance(obj, float):
        return finite_or_none(obj)
    if isinstance(obj, dict):
        return {k: _finite_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_json(v) for v in obj]
    return obj


OUTPUT_FILES = {"csv": "--csv", "plot": "--plot", "emit_worst": "--emit-worst", "emit_spec": "--emit-spec",
                "tuned": "-o",
                "population": "--population", "emit_counterexample": "--emit-counterexample"}  # every file a command writes (generate's -o is a folder)


def _check_outputs(args) -> None:
    """Every output file of the command checked before any work: a run never ends with some
    outputs written and a later one refused."""
    from ..files import check_writable

    for attr, flag in OUTPUT_FILES.items():
        if getattr(args, attr, None):
            check_writable(getattr(args, attr), flag)
    if args.command in ("init", "schema", "relaxation-test") and getattr(args, "output", None):
        check_writable(args.output, "-o")


def _json(obj, indent: int = 2) -> str:
    return json.dumps(_finite_json(obj), indent=indent, allow_nan=False)


def _load(path):
    from ..control.design import design
    from ..spec import load_spec

    return design(load_spec(path))


def cmd_design(a) -> int:
    from . import report

    if not -1.0 <= a.disk_skew <= 1.0:  # (NaN fails too)
        raise SpecError("<arguments>", "--disk-skew", repr(a.disk_skew), "a skew sigma from -1 to 1")
    d = _load(a.spec)
    for w in report.warnings_for(d):
        print(w, file=sys.stderr)
    if a.plot:
        from .plots import design_plot

        design_plot(a.plot, d)
    if a.json:
        print(_json({"hcsynth_version": __version__, "format_version": FORMAT_VERSION,
                     **report.design_json(d, a.disk_skew)}, indent=2))
    else:
        print(report.design_text(d, a.disk_skew))
    return 0


def cmd_simulate(a) -> int:
    from . import report
    from ..sim.metrics import metrics
    from ..sim.simulate import simulate

    d = _load(a.spec)
    for w in report.warnings_for(d):
        print(w, file=sys.stderr)
    from ..analysis.safety import FAIL_ON_DEFAULT, SAFETY_FLAGS, safety

    text = ",".join(FAIL_ON_DEFAULT) if a.fail_on is None else a.fail_on
    fail_on = [] if text.strip() == "none" else [f.strip() for f in text.split(",") if f.strip()]
    bad = [f for f in fail_on if f not in SAFETY_FLAGS]
    if bad:
        raise SpecError("<arguments>", "--fail-on", repr(",".join(bad)),
                        "none, or a comma list of " + ", ".join(SAFETY_FLAGS))
    tr = simulate(d)
    m = metrics(tr, d.spec.simulation.reference)
    safe = safety(tr, d)
    if a.csv:
        from ..files import write_text

        buf = io.StringIO()
        # s, N, N, m/s^2, N, m/s^2, fault bits (docs/api.md); with a reference filter, rf [N]; with a
        # moving surface, the robot's x and the surface's x_surf [m]; with a life cycle, the mode bit last
        moving = tr.surface is not None
        buf.write("t,r,F,u,y,p,faults" + (",rf" if tr.rf is not None else "") + (",x,x_surf" if moving else "")
                  + (",mode" if tr.mode is not None else "") + "\n")
        for k, row in enumerate(zip(tr.t, tr.r, tr.F, tr.u, tr.y, tr.p)):
            buf.write(",".join(repr(float(v)) for v in row) + f",{tr.faults}"
                      + (f",{float(tr.rf[k])!r}" if tr.rf is not None else "")
                      + (f",{float(tr.x[k])!r},{float(tr.surface[k])!r}" if moving else "")
                      + (f",{int(tr.mode[k])}" if tr.mode is not None else "") + "\n")
        write_text(a.csv, buf.getvalue())
    if a.plot:
        from .plots import simulation_plot

        simulation_plot(a.plot, d, tr, d.spec.simulation.tissue)
    if a.json:
        print(_json({"hcsynth_version": __version__, "format_version": FORMAT_VERSION, "name": d.spec.name, **m,
                     "safety": safe}, indent=2))
    else:
        print(report.simulate_text(d, m, d.spec.simulation.tissue))
        print(report.safety_text(safe, d.spec.simulation.surface.moving))
    failed = [f for f in fail_on if safe[f]]
    if failed:
        raise RequirementError(f"{a.spec}: --fail-on {', '.join(failed)}")
    return 0


def cmd_generate(a) -> int:
    from .. import backends
    from ..lower.model import lower
    from . import report

    d = _load(a.spec)
    for w in report.warnings_for(d, generating=True):
        print(w, file=sys.stderr)
    model = lower(d, a.precision)
    files = backends.render(model, a.target)
    paths = backends.write(files, a.output, force=a.force)
    if a.json:
        print(_json({"hcsynth_version": __version__, "format_version": FORMAT_VERSION, "name": d.spec.name,
                     "target": a.target, "precision": model.numeric.name, "spec_sha256": model.spec_sha256,
                     "files": paths}))
    else:
        for path in paths:
            print(path)
    return 0


def cmd_verify(a) -> int:
    from .progress import Progress
    from ..verify import verify

    d = _load(a.spec)
    from ..backends import TARGETS

    targets = tuple(TARGETS) if a.target == "all" else (a.target,)
    results = verify(d, targets, a.precision, progress=Progress(a.quiet))
    if a.json:
        from .report import verify_json

        print(_json({"hcsynth_version": __version__, "format_version": FORMAT_VERSION,
                     **verify_json(d.spec.name, results)}))
    else:
        _verify_table(d, results)
    bad = [c for c in results if not c.ok]
    if bad:
        raise VerificationError(f"{a.spec}: {len(bad)} of {len(results)} comparisons over tolerance "
                                f"(worst {max(c.max_rel_diff for c in bad):.3g} relative)")
    return 0


def _verify_table(d, results) -> None:
    print(f"{d.spec.name}: compiled controller against the Python reference")
    print(f"  {'target':<7} {'precision':<9} {'case':<26} {'steps':>6} {'max |du|':>10} {'rel. range':>10} "
          f"{'tolerance':>9}  faults  verdict")
    for c in results:
        print(f"  {c.target:<7} {c.precision:<9} {c.case:<26} {c.steps:>6} {c.max_abs_diff:>10.3g} "
              f"{c.max_rel_diff:>10.3g} {c.tolerance:>9.0e}  {'equal' if c.faults_equal else 'DIFFER':<6}  "
              f"{'ok' if c.ok else 'FAIL'}")


def cmd_compare(a) -> int:
    from ..sim import compare as cmp
    from .progress import Progress

    rows = cmp.compare(a.specs, progress=Progress(a.quiet))
    if a.csv:
        from ..files import write_text

        write_text(a.csv, cmp.csv_text(rows))
    if a.plot:
        from .plots import compare_plot

        compare_plot(a.plot, rows)
    if a.json:
        print(_json({"hcsynth_version": __version__, "format_version": FORMAT_VERSION,
                     "rows": [r.as_dict() for r in rows]}, indent=2))
    else:
        print(cmp.table(rows))
    return 0


def cmd_init(a) -> int:
    from ..init import starting_spec

    text = starting_spec(a.model, a.name)  # a bad --name is refused before anything is written
    if a.output and os.path.isdir(a.output):
        raise SpecError(a.output, "-o", "a folder", "the path of a new spec file")
    if a.output and os.path.exists(a.output) and not a.force:
        raise SpecError(a.output, "-o", "an existing file", "a new file (or --force)")
    return _print_or_write(text, a.output)


def _print_or_write(text: str, output: str | None) -> int:
    """``text`` to ``output`` (then its name is printed), or to stdout."""
    if output:
        from ..files import write_text

        write_text(output, text)
        print(output)
    else:
        print(text, end="")
    return 0


def cmd_schema(a) -> int:
    if a.markdown:
        from ..spec import key_table

        text = key_table() + "\n" + key_table("uncertainty")
    else:
        from ..schema import schema_text

        text = schema_text()
    return _print_or_write(text, a.output)


def cmd_completion(a) -> int:
    from .completion import script

    print(script(build_parser(), a.shell), end="")
    return 0


def cmd_check(a) -> int:
    from ..check import check

    findings, spec = check(a.dir, a.spec)
    ok = all(f.ok for f in findings)
    if a.json:
        print(_json({"hcsynth_version": __version__, "format_version": FORMAT_VERSION, "folder": a.dir, "spec": spec,
                     "ok": ok, "files": [{"file": f.file, "ok": f.ok, "reason": f.reason} for f in findings]}))
    else:
        for f in findings:
            print(f"{os.path.join(a.dir, f.file)}: {'ok' if f.ok else 'FAIL'}: {f.reason}")
    if not ok:
        bad = [f.file for f in findings if not f.ok]
        raise VerificationError(f"{a.dir}: not current: {', '.join(bad)}")
    return 0


def cmd_robustness(a) -> int:
    from ..robust import report as rep
    from ..robust.run import robustness
    from ..spec import load_spec
    from .progress import Progress

    cli_requirements = [rep.Requirement(r) for r in a.require or ()]
    for r in cli_requirements:
        r.check_measured(a.analysis)
    if a.workers is not None and a.workers < 1:
        raise SpecError("<arguments>", "--workers", repr(a.workers), "an integer >= 1")
    if a.samples is not None and not 1 <= a.samples <= 10**8:
        raise SpecError("<arguments>", "--samples", repr(a.samples), "an integer from 1 to 100000000")
    if a.seed is not None and not 0 <= a.seed < 2**63:
        raise SpecError("<arguments>", "--seed", repr(a.seed), "an integer from 0 to 2^63 - 1")
    spec = load_spec(a.spec)
    requirements = rep.spec_requirements(spec, robustness_only=True) + cli_requirements  # the spec's, then --require
    for r in requirements:
        r.check_measured(a.analysis)
    res = robustness(spec, samples=a.samples, seed=a.seed, workers=a.workers or 0, scheduler=a.scheduler,
                     engine=a.engine, progress=Progress(a.quiet), worst_by=a.worst_by, analysis=a.analysis)
    summary = res.summary
    if any(r.name == rep.CERTIFIED for r in requirements):  # one command demands the proof
        from ..analysis.certify import as_json, certify
        from ..control.design import design

        summary = {**summary, "certificate": as_json(certify(design(spec), progress=Progress(a.quiet)))}
    if a.csv:
        from ..files import write_text

        write_text(a.csv, rep.csv_text(res.per_sample))
    if a.emit_worst:
        from ..files import write_text

        write_text(a.emit_worst, f"# the worst sample ({summary['worst']['index']}, by {summary['worst']['by']}) of "
                   f"hcsynth robustness {os.path.basename(a.spec)}\n"
                   + _yaml_dump(rep.worst_spec(spec, summary)))
    if a.plot:
        from .plots import robustness_plot

        robustness_plot(a.plot, spec, res, requirements)
    if a.json:
        print(_json({"hcsynth_version": __version__, "format_version": FORMAT_VERSION, **summary,
                          "requirements": [{"requirement": r.text, "measured": r.measured(summary),
                                            "holds": r.holds(summary),
                                            **({"id": r.entry.id, "text": r.entry.text} if r.entry else {})}
                                           for r in requirements]}, indent=2))
    else:
        print(rep.text(summary, requirements))
    failed = [r.text for r in requirements if not r.holds(summary)]
    if failed:
        raise RequirementError(f"{a.spec}: {', '.join(failed)}")
    return 0


def cmd_report(a) -> int:
    from ..files import check_folder_writable, write_folder
    from ..robust import report as rep
    from . import dossier
    from .progress import Progress

    check_folder_writable(a.output, "-o")  # before any work
    for r in a.require or ():
        rep.Requirement(r)
    if a.workers is not None and a.workers < 1:
        raise SpecError("<arguments>", "--workers", repr(a.workers), "an integer >= 1")
    if a.samples is not None and not 1 <= a.samples <= 10**8:
        raise SpecError("<arguments>", "--samples", repr(a.samples), "an integer from 1 to 100000000")
    doc, ctx = dossier.gather(a.spec, a.require or (), a.samples, a.workers or 0, progress=Progress(a.quiet))
    text = dossier.page(doc, ctx)
    write_folder(a.output, {"index.html": text, "report.json": _json(doc) + "\n"})
    failed = [r["id"] for r in doc["requirements"] if r["status"] != "pass"]
    print(f"{a.spec}: dossier in {a.output}/index.html and report.json: "
          f"{len(doc['requirements']) - len(failed)} of {len(doc['requirements'])} requirements met"
          + (f"; FAILED: {', '.join(failed)}" if failed else ""))
    if failed:
        raise RequirementError(f"{a.spec}: requirements {', '.join(failed)} failed (the dossier says why)")
    return 0


def cmd_certify(a) -> int:
    from ..analysis.certify import as_json, certify, counterexample_spec
    from .progress import Progress
    from .report import certify_text

    if not 1 <= a.resolution <= 4096:
        raise SpecError("<arguments>", "--resolution", repr(a.resolution), "an integer from 1 to 4096")
    if a.workers is not None and a.workers < 1:
        raise SpecError("<arguments>", "--workers", repr(a.workers), "an integer >= 1")
    d = _load(a.spec)
    if d.spec.uncertainty is None:
        raise SpecError(a.spec, "uncertainty", "nothing (no uncertainty block)", "an uncertainty block: the box to certify")
    mapper = None
    if a.workers or a.scheduler:
        from ..robust.cluster import certify_mapper

        mapper = certify_mapper(a.workers or 0, a.scheduler, f"hcsynth-certify-{d.spec.sha256()[:16]}-{a.resolution}")
    cert = certify(d, resolution=a.resolution, progress=Progress(a.quiet), mapper=mapper)
    from ..robust.report import spec_requirements

    reqs = [r for r in spec_requirements(d.spec) if r.kind == "certified"]  # the spec's: what certify measures
    if a.emit_counterexample:
        if cert.counterexample is None:
            print(f"hcsynth: --emit-counterexample: no counterexample ({cert.verdict}): nothing written", file=sys.stderr)
        else:
            from ..files import write_text

            write_text(a.emit_counterexample, f"# a counterexample of hcsynth certify {os.path.basename(a.spec)}: "
                       f"linearly unstable (spectral radius {cert.counterexample['spectral_radius']:.6g})\n"
                       + _yaml_dump(counterexample_spec(d.spec, cert.counterexample)))
    if a.json:
        print(_json({"hcsynth_version": __version__, "format_version": FORMAT_VERSION, "name": d.spec.name,
                     **as_json(cert), **({"requirements": [
                         {"id": r.entry.id, "text": r.entry.text, "requirement": r.text, "measured": cert.verdict,
                          "holds": cert.verdict == "proved"} for r in reqs]} if reqs else {})}))
    else:
        print(certify_text(d.spec.name, cert))
        for r in reqs:
            print(f"  require {r.entry.id} {r.text}: {cert.verdict}: {'ok' if cert.verdict == 'proved' else 'FAILED'}")
    return 0 if cert.verdict == "proved" else 1


def cmd_tune(a) -> int:
    import shlex

    from ..spec import load_spec
    from ..tuning.search import tune
    from ..tuning.output import infeasible_text, trace_csv, tune_json, tune_report, tuned_text
    from .progress import Progress

    if a.workers is not None and a.workers < 1:
        raise SpecError("<arguments>", "--workers", repr(a.workers), "an integer >= 1")
    if a.seed is not None and not 0 <= a.seed < 2**63:
        raise SpecError("<arguments>", "--seed", repr(a.seed), "an integer from 0 to 2^63 - 1")
    spec = load_spec(a.spec)
    res = tune(spec, require=a.require or (), objective=a.objective, free=a.free, budget=a.budget, starts=a.starts,
               samples=a.samples, seed=a.seed or 0, fresh_samples=a.fresh_samples, workers=a.workers or 0,
               scheduler=a.scheduler, engine=a.engine, progress=Progress(a.quiet), maximize=a.maximize)
    from ..files import write_text

    if a.csv:
        write_text(a.csv, trace_csv(res))
    if a.plot:
        from .plots import tune_plot

        tune_plot(a.plot, res)
    command = "hcsynth " + " ".join(shlex.quote(w) for w in a.argv)
    if res.spec is not None:
        write_text(a.tuned, tuned_text(res, command))
    if a.json:
        print(_json({"hcsynth_version": __version__, "format_version": FORMAT_VERSION, "name": spec.name,
                     **tune_json(res, a.tuned if res.spec is not None else None)}))
    else:
        print(tune_report(spec.name, res, a.tuned))
    if res.spec is None:
        raise RequirementError(f"{a.spec}: {infeasible_text(res)}")
    return 0


def cmd_identify(a) -> int:
    from .. import identify as idf
    from ..identify import population as pop
    from ..identify.report import choose, design_force
    from .progress import Progress

    if len(a.data) > 1 and a.emit_spec:
        raise SpecError("<arguments>", "--emit-spec", f"{len(a.data)} tests", "one test (--population for many)")
    if a.force is not None and not a.emit_spec:
        raise SpecError("<arguments>", "--force", repr(a.force), "--force only with --emit-spec")
    st = pop.study(a.data, a.model, progress=Progress(a.quiet) if len(a.data) > 1 or a.model == "all" else None)
    for data, _ in st.tests:
        for w in data.warnings:
            print(f"warning: {w}", file=sys.stderr)
    said = []
    if a.emit_spec:  # checked before anything is written
        data, fits = st.tests[0]
        chosen = choose(fits, a.model)
        force, depth = design_force(data, chosen, a.force)
        r_note = (f"# observer.R = {idf.measured_r(data.noise_std):g} N^2: the variance of the force noise measured "
                  f"before contact ({data.noise_std * 1e3:.3g} mN rms)\n" if data.noise_std else
                  f"# observer.R = {idf.PAPER_R:g} N^2 (the paper's): the test has no samples before contact to "
                  f"measure its noise\n")
        spec_text = ("# identified by hcsynth " + __version__ + " from " + os.path.basename(a.data[0]) + "\n" + r_note
                     + _yaml_dump(idf.spec_for(chosen, force=force, indentation_max=depth * (1 + 1e-5),
                                               noise_std=data.noise_std)))
    if a.population:
        law, entries, left = st.population(a.model)
        pop_text = (f"# tissue population identified by hcsynth {__version__}: {law} fitted to {len(entries)} of "
                    f"{len(st.tests)} tests\n"
                    + "".join(f"# left out {os.path.basename(src)}: {why}\n" for src, why in left)
                    + _yaml_dump(entries))
    from ..files import write_text

    if a.emit_spec:
        write_text(a.emit_spec, spec_text)
        why = "the law asked for" if a.model != "all" else "selected: lowest BIC among the designable, non-degenerate fits"
        said.append(f"wrote {a.emit_spec}: {chosen.model} ({why}) designed at {force:g} N, x_s within the "
                    f"measured {depth * 1e3:.4g} mm")
    if a.population:
        write_text(a.population, pop_text)
        said.append(f"wrote {a.population}: {len(entries)} {law} tissues"
                    + (f" ({len(left)} left out: degenerate)" if left else ""))
    if a.plot:
        from .plots import identify_plot, identify_study_plot

        if len(st.tests) == 1:
            identify_plot(a.plot, *st.tests[0])
        else:
            identify_study_plot(a.plot, st)
    if a.json:
        doc = {"hcsynth_version": __version__, "format_version": FORMAT_VERSION}
        if len(st.tests) == 1:
            doc |= idf.report(*st.tests[0])
        else:
            doc |= {"tests": [idf.report(d, f) for d, f in st.tests], "summary": st.summary()}
        print(_json(doc, indent=2))
    else:
        if len(st.tests) == 1:
            print(idf.text(*st.tests[0]))
        else:
            print(pop.table(st))
    for line in said:
        print(line, file=sys.stderr)
    return 0


def _yaml_dump(obj) -> str:
    import yaml

    return yaml.safe_dump(obj, sort_keys=False)


def cmd_relaxation_test(a) -> int:
    from .. import identify as idf
    from ..files import write_text

    import math

    if not (math.isfinite(a.noise) and a.noise >= 0):
        raise SpecError("<arguments>", "--noise", repr(a.noise), "a noise standard deviation [N], finite and >= 0")
    if not (math.isfinite(a.sample_time) and 1e-6 <= a.sample_time <= 1.0):
        raise SpecError("<arguments>", "--sample-time", repr(a.sample_time), "a sample time [s] from 1e-6 to 1")
    if a.seed < 0:
        raise SpecError("<arguments>", "--seed", repr(a.seed), "an integer >= 0")
    contact = _tissue_argument(a.tissue)
    t, x, F = idf.synthetic_test(contact, noise_std=a.noise, seed=a.seed, sample_time=a.sample_time)
    write_text(a.output, idf.csv_text(t, x, F))
    print(f"{a.output}: {len(t)} samples of the relaxation protocol on {contact.model} "
          f"({', '.join(f'{k} = {v:g}' for k, v in contact.params.items())}), noise {a.noise:g} N")
    return 0


def _tissue_argument(words):
    """--tissue SPEC.yaml (its simulation.tissue) or --tissue MODEL NAME=VALUE ..."""
    from ..spec import MODEL_PARAMETERS, load_spec, parse_contact

    if len(words) == 1 and words[0].endswith((".yaml", ".yml")):
        return load_spec(words[0]).simulation.tissue
    model, params = words[0], {}
    for w in words[1:]:
        key, sep, value = w.partition("=")
        if not sep:
            raise SpecError("<arguments>", "--tissue", repr(w), "NAME=VALUE pairs after the model")
        try:
            params[key] = float(value)
        except ValueError:
            raise SpecError("<arguments>", f"--tissue {key}", repr(value), "a number") from None
    if model not in MODEL_PARAMETERS:
        raise SpecError("<arguments>", "--tissue", repr(model), "a spec file or one of " + ", ".join(MODEL_PARAMETERS))
    return parse_contact({"model": model, **params}, "--tissue", "<arguments>")


def _command(sub, func, progress: bool, name: str, spec: str | None = None, json_help: str | None = None,
             **kwargs) -> argparse.ArgumentParser:
    """A command's parser (``kwargs``: help, description, epilog) with its SPEC argument (``spec``:
    its help), ``--json`` (``json_help``), ``--quiet`` and the function it runs; ``progress``:
    whether the command prints progress on stderr at all."""
    c = sub.add_parser(name, **kwargs)
    if spec:
        c.add_argument("spec", help=spec)
    if json_help:
        c.add_argument("--json", action="store_true", help=json_help)
    c.add_argument("--quiet", action="store_true",
                   help="no progress on stderr" + ("" if progress else f" ({name} has none)"))
    c.set_defaults(func=func)
    return c


def _dask_options(c, what: str) -> None:
    """--workers K | --scheduler ADDRESS: where a command runs its parts on Dask."""
    where = c.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="K", help=f"{what} on a local Dask cluster of K single-threaded workers")
    where.add_argument("--scheduler", metavar="ADDRESS", help=f"{what} on an existing Dask scheduler, e.g. tcp://host:8786")


def build_parser() -> argparse.ArgumentParser:
    from ..backends import TARGETS
    from ..lower.numeric import NUMERICS
    from ..init import offered
    from ..physics.laws import MODEL_PARAMETERS

    p = _ArgumentParser(prog="hcsynth", description="Hunt-Crossley force-controller synthesis: YAML spec in, "
                                            "verified embeddable C out.",
                epilog=f"example: hcsynth design {EXAMPLE}")
    p.add_argument("--version", action="version", version=f"hcsynth {__version__}")
    sub = p.add_subparsers(dest="command", parser_class=_ArgumentParser, metavar="COMMAND")
    sub.required = True

    d = _command(sub, cmd_design, False, "design", help="linearization, plant, gains, margins",
                       description="Linearize the contact at the operating force, place the poles, "
                                   "compute the active observer and the stability margins.",
                       epilog=f"example: hcsynth design {EXAMPLE} --json", spec="YAML spec file", json_help="print the design as JSON (keys: docs/api.md)")
    d.add_argument("--plot", metavar="FILE.png|pdf|svg", help="Bode plot of the loop with the margins, and the pole map")
    d.add_argument("--disk-skew", type=float, default=0.0, metavar="SIGMA",
                   help="the disk margin's skew sigma in [-1, 1] (default 0: balanced; 1: the modulus margin)")

    s = _command(sub, cmd_simulate, False, "simulate", help="closed loop against the spec's (nonlinear) tissue",
                       description="Simulate the controller against simulation.tissue and report "
                                   "rise time, overshoot, MFE and STD.",
                       epilog=f"example: hcsynth simulate {EXAMPLE} --plot step.png", spec="YAML spec file", json_help="print the metrics as JSON")
    s.add_argument("--csv", metavar="FILE", help="write the trajectory (columns t,r,F,u,y,p,faults)")
    s.add_argument("--plot", metavar="FILE.png|pdf|svg", help="force, command and active state against time")
    fail = s.add_argument("--fail-on", metavar="FLAGS", help="exit 1 when any of these happens: none, or a comma list of "
                                                      "contact_loss, force_limit, saturated, unstable, static_error "
                                                      "(default: unstable,static_error)")
    from ..analysis.safety import FAIL_ON_DEFAULT, SAFETY_FLAGS  # the flag names, defined once

    fail.completion_words = ("none", ",".join(FAIL_ON_DEFAULT)) + SAFETY_FLAGS

    g = _command(sub, cmd_generate, False, "generate", help="write the controller's C (or C++/Eigen) sources",
                       description="Generate the embeddable controller. Writes into a temporary folder first; "
                                   "refuses a folder holding files hcsynth did not write or edited since, "
                                   "unless --force.",
                       epilog=f"example: hcsynth generate {EXAMPLE} -o build/hc_p5", spec="YAML spec file")
    g.add_argument("-o", "--output", required=True, metavar="DIR", help="folder to write into")
    g.add_argument("--target", choices=tuple(TARGETS), default="c", help=" or ".join(f"{n} ({getattr(t, 'description', n)}{', default' if n == 'c' else ''})"
                                                                  for n, t in TARGETS.items()))
    g.add_argument("--precision", choices=tuple(NUMERICS), help="override codegen.precision")
    g.add_argument("--force", action="store_true", help="overwrite foreign or hand-edited files")
    g.add_argument("--json", action="store_true", help="print what was written as JSON")

    certify_text = ("Decide whether every frozen closed loop over the spec's uncertainty box (uniform ranges, normal and "
                    "lognormal within uncertainty.certify_sigma std, choices, population members, the set-point range) "
                    "is Schur-stable: proved (zero exclusion and the argument principle over interval enclosures), "
                    "refuted with a counterexample, or inconclusive with what is left. Exit 0 proved, 1 refuted or "
                    "inconclusive.")
    ce = _command(sub, cmd_certify, True, "certify", help="prove every loop of the uncertainty box stable, or find one "
                  "that is not", description=certify_text, spec="YAML spec file with an uncertainty block",
                  epilog="example: hcsynth certify examples/robust-hc-p5.yaml --emit-counterexample unstable.yaml",
                  json_help="print the certificate as JSON")
    ce.add_argument("--resolution", type=int, default=64, metavar="R",
                    help="split unproved boxes down to 1/R of the box in every dimension (default 64)")
    ce.add_argument("--emit-counterexample", metavar="FILE.yaml", help="write a spec that simulates the counterexample")
    _dask_options(ce, "the cases")

    rp = _command(sub, cmd_report, True, "report", help="the design dossier: every requirement with its evidence, "
                  "one page", description="Gather the evidence of design, robustness, certify, verify, the MISRA "
                  "check and the footprint from the same functions as those commands, evaluate the spec's "
                  "requirements (and --require) against it, and write DIR/index.html (self-contained) and "
                  "DIR/report.json. Exit 1 when a requirement fails (the page still written).",
                  epilog="example: hcsynth report examples/robust-hc-p5.yaml -o dossier", spec="YAML spec file")
    rp.add_argument("-o", "--output", required=True, metavar="DIR", help="folder to write index.html and report.json into")
    rp.add_argument("--require", action="append", metavar="EXPR",
                    help="a requirement beside the spec's (as robustness --require; also verified, misra_clean, "
                         "MARGIN.design, flash_bytes.m4 ...); repeatable")
    rp.add_argument("--samples", type=int, metavar="N", help="robustness samples (default: the spec's)")
    rp.add_argument("--workers", type=int, metavar="K", help="robustness on K local Dask workers")

    v = _command(sub, cmd_verify, True, "verify", help="compile the generated controller and compare it with the Python reference",
                       description="Generate, compile with the system compiler (strict warnings), and run the "
                                   "compiled controller in the spec's closed loop and on a replay of faults and "
                                   "random inputs. Exit 1 if any difference is over tolerance.",
                       epilog=f"example: hcsynth verify {EXAMPLE} --target all", spec="YAML spec file")
    v.add_argument("--target", choices=tuple(TARGETS) + ("all",), default="c")
    v.add_argument("--precision", choices=tuple(NUMERICS), help="override codegen.precision")
    v.add_argument("--json", action="store_true", help="print the comparisons as JSON")

    c = _command(sub, cmd_compare, True, "compare", help="one table of metrics and margins for several specs",
                       description="Design and simulate each spec; print rise time, overshoot, MFE, STD and "
                                   "the margins side by side. The paper's comparison of HC, Kelvin-Boltzmann "
                                   "and elastic controllers: hcsynth compare examples/paper-*.yaml",
                       epilog="example: hcsynth compare examples/paper-*.yaml --plot fig11.png")
    c.add_argument("specs", nargs="+", metavar="SPEC", help="YAML spec files")
    c.add_argument("--json", action="store_true", help="print the rows as JSON")
    c.add_argument("--csv", metavar="FILE", help="write the table as CSV")
    c.add_argument("--plot", metavar="FILE.png|pdf|svg", help="one panel per pole: force against time per spec")

    it = _command(sub, cmd_init, False, "init", help="write a commented starting spec for a law",
                        description="A commented spec designing on the law (the paper's parameters), that "
                                    "hcsynth design accepts as it is.",
                        epilog="example: hcsynth init --model kelvin_boltzmann -o kb.yaml")
    it.add_argument("--model", required=True, choices=offered())
    it.add_argument("--name", help="the spec's name (the C prefix; default my_<model>)")
    it.add_argument("-o", "--output", metavar="FILE", help="write here (default: print)")
    it.add_argument("--force", action="store_true", help="overwrite an existing file")

    sc = _command(sub, cmd_schema, False, "schema", help="print the JSON Schema of a spec (for editors)",
                        description="The spec's JSON Schema (draft 2020-12) from its own description "
                                    "(hcsynth.spec), or with --markdown the key tables of docs/spec.md.",
                        epilog="example: hcsynth schema -o spec.schema.json")
    sc.add_argument("--markdown", action="store_true",
                    help="print the key tables of docs/spec.md (every key, its unit, what is allowed, its default)")
    sc.add_argument("-o", "--output", metavar="FILE", help="write here (default: print)")

    co = _command(sub, cmd_completion, False, "completion", help="print a shell completion script",
                        description="Completion of commands, options and their choices for bash or zsh.",
                        epilog='example: eval "$(hcsynth completion bash)"  (or add it to ~/.bashrc)')
    co.add_argument("shell", choices=("bash", "zsh"))

    ck = _command(sub, cmd_check, False, "check", help="prove a committed generated folder current (firmware CI)",
                        description="Every file's banner and content hash intact, one spec for all, the spec's "
                                    "hash unchanged, and a regeneration byte-identical. Exit 1 naming the file "
                                    "and the reason otherwise.",
                        epilog="example: hcsynth check firmware/controllers/hc_p5 examples/paper-hc-p5.yaml")
    ck.add_argument("dir", metavar="DIR", help="the folder hcsynth generate wrote")
    ck.add_argument("spec", metavar="SPEC", nargs="?", help="the spec (default: the banner's spec file, found "
                                                            "beside the folder or in the working directory)")
    ck.add_argument("--json", action="store_true", help="print the findings as JSON")

    rb = _command(sub, cmd_robustness, True, "robustness", help="the controller over uncertain tissues, robots, delays and set-points",
                        description="Draw the spec's uncertainty: block, run every sample's closed loop (the "
                                    "generated controller compiled for the host, or the numpy batch) and the "
                                    "linear analysis of its true loop; report probabilities of instability, "
                                    "contact loss, force limit, saturation and overshoot, and percentiles of the "
                                    "metrics and margins.",
                        epilog="example: hcsynth robustness examples/robust-hc-p5.yaml --workers 2 "
                               "--plot robust.png --require 'p_unstable<=0.5'", spec="YAML spec file with an uncertainty: block")
    rb.add_argument("--samples", type=int, help="override uncertainty.samples")
    rb.add_argument("--seed", type=int, help="override uncertainty.seed")
    _dask_options(rb, "the samples")
    from ..robust.chunk import ANALYSES, ENGINES

    rb.add_argument("--engine", choices=ENGINES, default="auto",
                    help="c: the generated controller compiled for the host; numpy: the Python batch; "
                         "auto (default): c when a C compiler exists")
    rb.add_argument("--analysis", choices=ANALYSES, default="both",
                    help="both (default): every sample simulated and its linear loop analysed; linear: the linear "
                         "verdict and margins alone (no closed loop); simulation: the closed loops and the "
                         "eigenvalue verdict, no margins")
    rb.add_argument("--json", action="store_true", help="print the summary as JSON")
    rb.add_argument("--csv", metavar="FILE", help="write one row per sample (parameters, metrics, flags)")
    rb.add_argument("--plot", metavar="FILE.png|pdf|svg", help="histograms and each metric against each uncertain parameter")
    rb.add_argument("--emit-worst", metavar="FILE.yaml", help="write the worst sample as a plain spec")
    from ..robust.summary import worst_by_keys

    rb.add_argument("--worst-by", choices=worst_by_keys(), default="failure",
                    help="how the worst sample is chosen: failure (default: linearly unstable by spectral radius, "
                         "then diverged, then the smallest PM, then the largest MFE), or the largest spectral "
                         "radius / MFE / overshoot / peak, or the smallest margin")
    rb.add_argument("--require", action="append", metavar="EXPR",
                    help="a requirement, e.g. 'p_unstable<=0' or 'overshoot_n.p95<0.2' (repeatable): exit 1 "
                         "when one fails")

    from ..tuning.knobs import DEFAULT_OBJECTIVE, KNOBS

    tu = _command(sub, cmd_tune, True, "tune", help="search the design knobs to meet requirements over the uncertainty",
                  description="Search the design's knobs (poles, observer weights, the design tissue) to minimize "
                              "an objective over the spec's uncertainty subject to requirements: every candidate "
                              "scored on the same draws (a linear screen first, then the closed loops), pattern "
                              "search from seeded starts, the best certified when asked and re-checked on fresh "
                              "draws. Writes the tuned spec (the input with only knobs changed, each change "
                              "commented). Exit 1 when nothing meets the requirements within the budget.",
                  epilog="example: hcsynth tune examples/robust-hc-p5.yaml -o tuned.yaml --require 'p_unstable<=0' "
                         "--require certified --csv trace.csv", spec="YAML spec file with an uncertainty: block",
                  json_help="print what was found as JSON")
    tu.add_argument("-o", "--output", dest="tuned", required=True, metavar="TUNED.yaml", help="the tuned spec")
    tu.add_argument("--require", action="append", metavar="EXPR",
                    help="a requirement (the robustness grammar, or certified); repeatable")
    tu.add_argument("--objective", default=DEFAULT_OBJECTIVE, metavar="METRIC.STAT",
                    help=f"the statistic to minimize (default {DEFAULT_OBJECTIVE})")
    tu.add_argument("--maximize", action="store_true", help="maximize the objective instead (e.g. "
                    "--objective phase_margin_deg.p5 --maximize)")
    tu.add_argument("--free", action="append", choices=KNOBS, metavar="KNOB",
                    help=f"a knob to move ({', '.join(KNOBS)}; repeatable; default: every one the spec allows)")
    tu.add_argument("--budget", type=int, default=60, metavar="N", help="candidates to evaluate (default 60)")
    tu.add_argument("--starts", type=int, default=3, metavar="K", help="pattern searches: from the spec's own "
                    "design and the K - 1 best of the points explored (drawn with the seed; default 3)")
    tu.add_argument("--samples", type=int, default=200, metavar="N", help="the common draws a candidate is scored on "
                    "(default 200)")
    tu.add_argument("--fresh-samples", type=int, default=2000, metavar="N",
                    help="the fresh draws (seed + 1) the winner is re-checked on (default 2000)")
    tu.add_argument("--seed", type=int, help="the search's and the draws' seed (default 0)")
    tu.add_argument("--engine", choices=ENGINES, default="auto", help="the closed loops' engine (as robustness)")
    tu.add_argument("--csv", metavar="FILE", help="the trace: one row per candidate (knobs, objective, requirements)")
    tu.add_argument("--plot", metavar="FILE.png|pdf|svg", help="the objective against evaluations and against the "
                    "tightest requirement")
    _dask_options(tu, "the pattern searches")

    i = _command(sub, cmd_identify, True, "identify", help="fit contact models to relaxation tests",
                       description="Fit one contact law (or all) to relaxation tests with columns t,x,F "
                                   "[s, m, N]: contact and phases found in the data, parameters with standard "
                                   "errors, reconstruction MFE/STD per phase, Kruskal-Wallis tests; with several "
                                   "tests a table across them and a tissue population.",
                       epilog="example: hcsynth identify test.csv --model all --plot fit.png --emit-spec tissue.yaml")
    i.add_argument("data", metavar="DATA.csv", nargs="+", help="relaxation tests, columns t,x,F with a header row")
    i.add_argument("--model", required=True, choices=tuple(MODEL_PARAMETERS) + ("all",))
    i.add_argument("--json", action="store_true", help="print the fits as JSON")
    i.add_argument("--plot", metavar="FILE.png|pdf|svg",
                   help="one test: forces with phases, residual, force against indentation and log time; several: "
                        "each law's error per test")
    i.add_argument("--emit-spec", metavar="FILE", help="write a spec designing on the fitted (selected) law (one test)")
    i.add_argument("--force", type=float, metavar="N",
                   help="the emitted spec's operating force (default: half the fitted law's static force at the "
                        "test's deepest indentation); its "
                        "equilibrium must lie within the measured indentation")
    i.add_argument("--population", metavar="FILE.yaml",
                   help="write every test's fit of the law (--model, or the one selected most often) as a tissue "
                        "population for uncertainty.tissue.population")

    r = _command(sub, cmd_relaxation_test, False, "relaxation-test", help="write a synthetic relaxation test",
                       description="The paper's protocol (from 0.5 N contact, ramp 15 mm in 0.5 s, hold 20 s, "
                                   "ramp back in 1 s) on a contact law, with optional sensor noise.",
                       epilog="example: hcsynth relaxation-test --tissue hunt_crossley K=2000 lambda=40000 "
                              "beta=1.23 --noise 0.01 -o hc.csv")
    r.add_argument("--tissue", nargs="+", required=True, metavar="SPEC_OR_MODEL",
                   help="a spec file (its simulation.tissue), or a model and NAME=VALUE parameters")
    r.add_argument("-o", "--output", required=True, metavar="DATA.csv")
    r.add_argument("--noise", type=float, default=0.0, help="Gaussian force noise [N] (default 0)")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--sample-time", type=float, default=1e-3, help="[s] (default 0.001)")
    return p


_MODULE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")


def load_extensions() -> tuple[str, ...]:
    """Import the modules named in $HCSYNTH_EXTENSIONS (comma-separated module names, found on
    sys.path), each registering its laws, distributions, margins or targets when imported
    (docs/extending.md). A name that is not a module name, or a module that fails to import or
    to register, is refused in one line (exit 2). Nothing else of the variable is run."""
    import importlib

    names = tuple(n.strip() for n in os.environ.get("HCSYNTH_EXTENSIONS", "").split(",") if n.strip())
    for name in names:
        if not _MODULE.match(name) or len(name) > 200:
            raise SpecError("<environment>", "HCSYNTH_EXTENSIONS", repr(name[:80]),
                            "comma-separated Python module names (a.b.c)")
        try:
            importlib.import_module(name)
        except Exception as e:  # noqa: BLE001 - whatever the extension raised, one line
            raise SpecError("<environment>", "HCSYNTH_EXTENSIONS", f"{name}: {type(e).__name__}: "
                            f"{str(e).splitlines()[0] if str(e) else ''}"[:300],
                            "modules importable from sys.path (PYTHONPATH) that register cleanly") from None
    return names


def main(argv=None) -> int:
    try:
        load_extensions()
    except HcsynthError as e:
        print(f"hcsynth: {e}", file=sys.stderr)
        return 2
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        args.argv = list(sys.argv[1:] if argv is None else argv)  # what reproduces the run (tune's header)
        if getattr(args, "plot", None):  # a bad extension is refused before any work
            from .plots import plot_format

            plot_format(args.plot)
        _check_outputs(args)
        return args.func(args)
    except VerificationError as e:
        print(f"hcsynth: verification failed: {e}", file=sys.stderr)
        return 1
    except RequirementError as e:
        print(f"hcsynth: requirement failed: {e}", file=sys.stderr)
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
