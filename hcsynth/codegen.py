"""Templates -> generated C99 / C++17-Eigen controllers.

One jinja2 environment (StrictUndefined, trim_blocks, lstrip_blocks,
keep_trailing_newline) renders the templates of ``templates/<target>/``. The C step
prints the straight-line :func:`hcsynth.step.program` verbatim, so it performs the
Python reference's arithmetic in the same order.

Every generated file opens with a banner: hcsynth's version, the template, the
spec's file name and SHA-256, the design's key numbers, and the SHA-256 of the
file's body, so edits can be detected. No timestamp: the same spec regenerates
byte-identical files.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import os
import re
import shutil
import tempfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import jinja2
import numpy as np

from . import __version__
from .errors import SpecError
from .step import FAULT_BITS, Program, _tri, initial_weights, program

TARGETS = ("c", "eigen")
BANNER_END = " * end of banner\n */\n"


def template_dir() -> Path:
    """$HCSYNTH_TEMPLATES, else ``templates/`` of a checkout, else the installed copy."""
    env = os.environ.get("HCSYNTH_TEMPLATES")
    if env:
        return Path(env)
    here = Path(__file__).resolve().parent.parent / "templates"
    if (here / "c").is_dir():
        return here
    return Path(str(resources.files("hcsynth"))) / "templates"


@functools.lru_cache(maxsize=4)
def _environment(folder: str) -> jinja2.Environment:
    return jinja2.Environment(loader=jinja2.FileSystemLoader(folder), undefined=jinja2.StrictUndefined,
                              trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True, autoescape=False)


def environment() -> jinja2.Environment:
    """The one template environment (per template folder)."""
    return _environment(str(template_dir()))


# ---------------------------------------------------------------------------------
# numbers and expressions


def literal(v: float, precision: str) -> str:
    """A C literal that round-trips ``v`` in the given precision (float: ``f`` suffix)."""
    if precision == "float":
        s = str(np.float32(v))
    else:
        s = repr(float(v))
    if not np.isfinite(float(v)):  # pragma: no cover - designs are finite
        raise ValueError(f"non-finite constant {v!r}")
    if "e" not in s and "." not in s:
        s += ".0"
    return s + ("f" if precision == "float" else "")


def c_expr(terms, var, lit) -> str:
    """Print a sum in the order of :func:`hcsynth.step.tree`, parenthesized, exactly as the
    Python reference evaluates it. ``a + (-c)*x`` is printed ``a - c*x``: the same number
    in IEEE arithmetic (x - y is x + (-y), and (-c)*x is -(c*x))."""
    from .step import Term, tree

    def leaf(t, positive: bool = False) -> str:
        c = abs(t.coef) if positive else t.coef
        if t.a is None:
            return lit(c)
        factors = "*".join([var(t.a)] + ([var(t.b)] if t.b else []))
        if c == 1.0:
            return factors
        if c == -1.0:
            return "-" + factors
        return f"{lit(c)}*{factors}"

    def node(n, top: bool = False) -> str:
        if isinstance(n, Term):
            return leaf(n)
        left, right = n
        if isinstance(right, Term) and right.coef < 0:
            text = f"{node(left)} - {leaf(right, positive=True)}"
        else:
            text = f"{node(left)} + {node(right)}"
        return text if top else f"({text})"

    return node(tree(tuple(terms)), top=True)


@dataclass(frozen=True)
class Statement:
    name: str
    expr: str


def _statements(prog: Program, var, lit, one: str) -> list[Statement]:
    out = []
    for a in prog.assigns:
        if a.recip:
            out.append(Statement(a.target, f"{one} / {var(a.terms[0].a)}"))
        else:
            out.append(Statement(a.target, c_expr(a.terms, var, lit)))
    return out


def _fmt(v: float) -> str:
    return f"{v:.6g}"


def _pole(p: complex) -> str:
    return _fmt(p.real) if p.imag == 0 else f"{_fmt(p.real)}{p.imag:+.6g}j"


# ---------------------------------------------------------------------------------
# rendering


def context(d, precision: str, spec_file: str) -> dict:
    """Everything the templates need, from the one :class:`Design`."""
    spec = d.spec
    prefix = spec.name
    n = d.order
    m = n + 1
    prog = program(d)
    time_varying = spec.observer.gain == "time_varying"
    packed = [(i, j) for i in range(m) for j in range(i, m)]
    pidx = {_tri(i, j): k for k, (i, j) in enumerate(packed)}

    def lit(v):
        return literal(v, precision)

    gains = set(prog.gains)

    def var_c(name: str) -> str:  # the gains K{i} are locals of the covariance block
        if name.startswith("xa"):
            return f"s->xa[{name[2:]}]"
        if name in pidx:
            return f"s->P[{pidx[name]}]"
        if name == "u":
            return "s->u"
        return name

    def var_frozen(name: str) -> str:  # once frozen, the gains are the stored ones
        return f"s->K[{name[1:]}]" if name in gains else var_c(name)

    commits = [(f"xa[{i}]", f"xn{i}") for i in range(m)]
    lim = spec.limits
    real = "float" if precision == "float" else "double"
    c = spec.contact
    params = ", ".join(f"{k} = {_fmt(v)}" for k, v in c.params.items())
    ob = spec.observer
    return {
        "prefix": prefix,
        "PREFIX": prefix.upper(),
        "real": real,
        "precision": precision,
        "n": n,
        "m": m,
        "time_varying": time_varying,
        "np": len(packed),
        "diag": [k for k, (i, j) in enumerate(packed) if i == j],
        "statements": _statements(prog, var_c, lit, lit(1.0)),
        "statements_frozen": _statements(prog, var_frozen, lit, lit(1.0)),
        "cov_statements": _statements(dataclasses.replace(prog, assigns=prog.covariance), var_c, lit, lit(1.0)),
        "cov_next": [f"Pn{i}_{j}" for i, j in packed],
        "commits": commits,
        "checks": [f"xn{i}" for i in range(m)],
        "command": prog.command,
        "u_max": None if lim.u_max is None else lit(lim.u_max),
        "force_max": None if lim.force_max is None else lit(lim.force_max),
        "zero": lit(0.0),
        "p0": lit(ob.P0),
        "ts": lit(spec.sample_time),
        "sha256": spec.sha256(),
        "faults": [(name, bit, text) for name, bit, text in FAULT_BITS],
        # dense matrices for the Eigen target (row-major literal lists)
        "D_a": [lit(v) for v in np.ravel(d.Phi_a_minus_I, order="F")],
        "D": [lit(v) for v in np.ravel(d.discrete.Phi_minus_I, order="F")],
        "Gamma": [lit(v) for v in np.ravel(d.discrete.Gamma)],
        "one": lit(1.0),
        "K": [lit(v) for v in np.ravel(d.kalman_gain)],
        "L_aug": [lit(v) for v in np.ravel(d.L_aug)],
        "Q": [lit(v) for v in np.diag(d.Q)],
        "R": lit(d.R),
        "Lr": lit(d.Lr),
        "initial_weights": [(i, lit(w)) for i, w in enumerate(initial_weights(d)) if i > 0 and w != 0.0],
        **_one_step_context(d, time_varying, lit),
        "banner": {
            "version": __version__,
            "spec_file": spec_file,
            "model": f"{c.model} ({params})" + (f", damping x^(beta-1)" if c.damping_exponent != "beta" else ""),
            "force": _fmt(spec.force),
            "poles": ", ".join(_pole(p) for p in spec.poles),
            "observer": f"Qx = {_fmt(ob.Qx)}, Qp = {_fmt(ob.Qp)}, R = {_fmt(ob.R)}, gain = {ob.gain}"
                        + (f", P0 = {_fmt(ob.P0)}" if time_varying else ""),
            "ts": _fmt(spec.sample_time),
            "kv": _fmt(spec.velocity_damping),
            "limits": ("none (no saturation, no force fault)" if lim.u_max is None and lim.force_max is None else
                       f"u_max = {'none' if lim.u_max is None else _fmt(lim.u_max)}, "
                       f"force_max = {'none' if lim.force_max is None else _fmt(lim.force_max)}"),
        },
    }


def _one_step_context(d, time_varying: bool, lit) -> dict:
    """The steady-state one-step matrices for the Eigen target (column-major literals)."""
    if time_varying:
        return {}
    from .step import one_step

    Mv, ga, c_x, c_u, c_e = one_step(d)
    return {"Mv": [lit(v) for v in np.ravel(Mv, order="F")], "ga": [lit(v) for v in ga],
            "c_x": [lit(v) for v in c_x], "c_u": lit(c_u), "c_e": lit(c_e)}


def files_for(target: str, name: str) -> list[tuple[str, str]]:
    """(output file, template) pairs of a target."""
    if target == "c":
        return [(f"{name}.h", "c/controller.h.j2"), (f"{name}.c", "c/controller.c.j2"),
                ("CMakeLists.txt", "c/CMakeLists.txt.j2")]
    if target == "eigen":
        return [(f"{name}.hpp", "eigen/controller.hpp.j2"), ("CMakeLists.txt", "eigen/CMakeLists.txt.j2")]
    raise ValueError(target)


def render(d, target: str = "c", precision: str | None = None, spec_file: str | None = None) -> dict[str, str]:
    """Render a target's files: {file name: text}. Pure: nothing is written."""
    precision = precision or d.spec.precision
    spec_file = spec_file or os.path.basename(d.spec.source)
    ctx = context(d, precision, spec_file)
    env = environment()
    out = {}
    for fname, tmpl in files_for(target, d.spec.name):
        body = env.get_template(tmpl).render(**ctx)
        head = banner(env, ctx, tmpl, body)
        out[fname] = (_hash_comments(head) if fname == "CMakeLists.txt" else head) + body
    return out


def banner(env, ctx: dict, template: str, body: str) -> str:
    digest = hashlib.sha256(body.encode()).hexdigest()
    return env.get_template("banner.j2").render(template=template, content_sha256=digest, **ctx["banner"],
                                                 precision=ctx["precision"], sha256=ctx["sha256"])


def _hash_comments(c_banner: str) -> str:
    """The C banner as '#' comments (CMake)."""
    lines = c_banner.splitlines()[1:-1]  # drop "/*" and " */"
    return "".join("#" + line[2:].rstrip() + "\n" if line.startswith(" *") else "#\n" for line in lines)


_ENDS = (BANNER_END, "# end of banner\n")
_CONTENT_ANY = re.compile(r"^(?: \*|#) content sha256: ([0-9a-f]{64})$", re.M)


def edited(text: str) -> bool | None:
    """True if a generated file's body no longer matches its banner hash; None if no banner."""
    end = next((e for e in _ENDS if e in text), None)
    if end is None:
        return None
    head, body = text.split(end, 1)
    m = _CONTENT_ANY.search(head)
    if m is None:
        return None
    return hashlib.sha256(body.encode()).hexdigest() != m.group(1)


# ---------------------------------------------------------------------------------
# writing


def write(files: dict[str, str], out_dir: str, force: bool = False, _fail_after: int | None = None) -> list[str]:
    """Write rendered files into ``out_dir`` without ever leaving it half-written.

    The files are written into a temporary folder beside ``out_dir`` first. A new
    ``out_dir`` is then that folder, renamed; an existing one gets each file moved in
    by ``os.replace``. Unless ``force``, refuse a folder that holds files hcsynth did
    not write or generated files edited since (their banner hash no longer matches).
    ``_fail_after`` simulates a failure after that many files (tests only).
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise SpecError(str(out), "-o", "a file, not a folder", "a folder to generate into")
    if out.is_dir() and not force:
        foreign, changed = [], []
        for p in sorted(out.iterdir()):
            if p.is_dir():
                foreign.append(p.name + "/")
                continue
            try:
                state = edited(p.read_text(encoding="utf-8"))
            except (OSError, UnicodeDecodeError):
                state = None
            if state is None:
                foreign.append(p.name)
            elif state:
                changed.append(p.name)
        if foreign or changed:
            what = "; ".join(x for x in (
                f"files hcsynth did not write: {', '.join(foreign)}" if foreign else "",
                f"generated files edited by hand: {', '.join(changed)}" if changed else "") if x)
            raise SpecError(str(out), "-o", what, "a folder holding only unedited hcsynth output (or --force)")
    parent = out.resolve().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise SpecError(str(out), "-o", f"a folder that cannot be created ({e.strerror})",
                        "a writable path") from None
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.hcsynth-", dir=str(parent)))
    try:
        for k, (fname, text) in enumerate(sorted(files.items())):
            if _fail_after is not None and k >= _fail_after:
                raise OSError("simulated failure half-way through generation")
            with open(tmp / fname, "w", encoding="utf-8", newline="\n") as f:
                f.write(text)
        if not out.exists():
            os.replace(tmp, out)
            return [str(out / f) for f in sorted(files)]
        for fname in sorted(files):
            os.replace(tmp / fname, out / fname)
        return [str(out / f) for f in sorted(files)]
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
