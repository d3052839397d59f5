"""What every printed backend shares: the template environment, the banner, and the
printing of the model's straight-line program as C-family expressions.

One jinja2 environment (StrictUndefined, trim_blocks, lstrip_blocks,
keep_trailing_newline) renders ``templates/<backend>/`` and the macros of
``templates/common/``. Every generated file opens with a banner: hcsynth's version, the
template, the spec's file name and SHA-256, the design's key numbers, and the SHA-256
of the file's body, so edits can be detected. No timestamp: the same spec regenerates
byte-identical files.
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Callable, Mapping

import jinja2

from ..lower.program import Program, Term, tree

BANNER_END = " * end of banner\n */\n"


def template_dir() -> Path:
    """$HCSYNTH_TEMPLATES, else ``templates/`` of a checkout, else the installed copy."""
    env = os.environ.get("HCSYNTH_TEMPLATES")
    if env:
        return Path(env)
    here = Path(__file__).resolve().parents[2] / "templates"
    if (here / "c").is_dir():
        return here
    return Path(str(resources.files("hcsynth"))) / "templates"


@functools.lru_cache(maxsize=8)
def _environment(folders: tuple[str, ...]) -> jinja2.Environment:
    return jinja2.Environment(loader=jinja2.FileSystemLoader(list(folders)), undefined=jinja2.StrictUndefined,
                              trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True, autoescape=False)


def environment(own: str | os.PathLike | None = None) -> jinja2.Environment:
    """The one template environment (per template folder); ``own``: a target's own template
    folder, searched before the shared one."""
    shared = str(template_dir())
    return _environment((str(own), shared) if own else (shared,))


def c_expr(terms, var, lit) -> str:
    """Print a sum in the order of :func:`hcsynth.lower.program.tree`, parenthesized, exactly
    as the Python reference evaluates it. ``a + (-c)*x`` is printed ``a - c*x``: the same
    number in IEEE arithmetic (x - y is x + (-y), and (-c)*x is -(c*x))."""

    def leaf(t, positive: bool = False, inner: bool = True) -> str:
        """A term; inside a sum a product is parenthesized (MISRA C:2012 rule 12.1: the
        precedence made explicit; the same arithmetic)."""
        c = abs(t.coef) if positive else t.coef
        if t.a is None:
            return lit(c)
        factors = "*".join([var(t.a)] + ([var(t.b)] if t.b else []))
        if c == 1.0:
            text = factors
        elif c == -1.0:
            return "-" + (f"({factors})" if t.b else factors)
        else:
            text = f"{lit(c)}*{factors}"
        return f"({text})" if inner and "*" in text else text

    def node(n, top: bool = False) -> str:
        if isinstance(n, Term):
            return leaf(n, inner=not top)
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


def statements(assigns, var, lit) -> list[Statement]:
    """The assignments as C-family statements (``var`` maps a program name to an lvalue)."""
    one = lit(1.0)
    return [Statement(a.target, f"{one} / {var(a.terms[0].a)}" if a.recip else c_expr(a.terms, var, lit))
            for a in assigns]


@dataclass(frozen=True)
class Storage:
    """Where a C-family backend keeps the controller: the one record its templates and
    :func:`step_context` print from. ``xa(i)``, ``P(k)``, ``K(i)`` and ``rf(i)`` give the
    lvalues of the augmented state, the packed covariance, the stored gain and the reference
    filter's state for an index (an int, or a loop variable's name); ``u`` the last applied
    command, ``faults`` and ``gain_frozen`` their lvalues; ``real`` and ``finite`` the type and
    the finite test; ``nxa`` the state size's name; ``bit`` each fault bit's name; ``finish``
    the statement that hands the sample's command back (None: the step leaves it in ``u``); with a
    life cycle, ``life(field)`` the lvalue of its velocity estimate, mode, counter and entered modes,
    ``mode`` each mode bit's name, ``engage(un)`` the call of the bumpless engage."""

    real: str
    finite: str
    faults: str
    u: str
    xa: Callable[[object], str]
    P: Callable[[object], str]
    K: Callable[[object], str]
    rf: Callable[[object], str]
    gain_frozen: str
    nxa: str
    bit: Mapping[str, str]
    finish: str | None = "result = u;"
    life: Callable[[str], str] | None = None  # the life cycle's vh, mode, count, entered (hcsynth.lower.lifecycle)
    mode: Mapping[str, str] | None = None  # each mode bit's name
    engage: Callable[[str], str] | None = None  # the statement engaging from y and a command's expression


def step_context(model, lv: Storage) -> dict:
    """The program and its commits as a C-family backend with storage ``lv`` prints them
    (``lv`` itself is in the context: the templates' storage names)."""
    state, cov, gain, u, ref = lv.xa, lv.P, lv.K, lv.u, lv.rf
    prog: Program = model.program
    lit = model.numeric.literal
    m = model.augmented
    pidx = {name: k for k, name in enumerate(prog.cov_state)}
    ridx = {name: k for k, name in enumerate(prog.ref_state)}
    gains = set(prog.gains)

    def var(name: str) -> str:  # the gains K{i} are locals of the covariance block
        if name == "vh":
            return lv.life(name)
        if name.startswith("xa"):
            return state(int(name[2:]))
        if name in ridx:
            return ref(ridx[name])
        if name in pidx:
            return cov(pidx[name])
        return u if name == "u" else name

    def var_frozen(name: str) -> str:  # once frozen, the gains are the stored ones
        return gain(int(name[1:])) if name in gains else var(name)

    sched = prog.schedule
    schedule = None
    if sched is not None:
        # one index search per scheduling variable, the loop's first: si, sf (and si_r, sf_r on r)
        looks = [{"variable": var(v), "on": v, "sigma": "sigma" + sfx, "i": "si" + sfx, "k": "sk" + sfx,
                  "f": "sf" + sfx} for v, sfx in zip(sched.variables, ("", "_r"))]
        at = {lk["on"]: lk for lk in looks}
        schedule = {"n": len(sched.grid), "names": list(sched.names), "looks": looks,
                    "coefficients": [(name, at[v]["i"], at[v]["f"]) for name, v in zip(sched.names, sched.on)],
                    "grid": ", ".join(lit(v) for v in sched.grid), "inv": ", ".join(lit(v) for v in sched.inv),
                    "tables": [", ".join(lit(v) for v in t) for t in sched.tables],
                    "deltas": [", ".join(lit(v) for v in t) for t in sched.deltas], "on": sched.variable}
    return {
        "schedule": schedule,
        "statements": statements(prog.assigns, var, lit),
        "statements_frozen": statements(prog.assigns, var_frozen, lit),
        "cov_statements": statements(prog.covariance, var, lit),
        "commits": [(state(i), name) for i, name in enumerate(prog.next_state)]
                   + [(ref(i), name) for i, name in enumerate(prog.ref_next)],
        "ref_init": [(ref(i), how) for i, how in enumerate(prog.ref_init)],
        "nrf": len(prog.ref_state),
        "cov_commits": [(cov(k), name) for k, name in enumerate(prog.cov_next)],
        "gain_commits": [(gain(i), name) for i, name in enumerate(prog.gains)],
        "checks": list(prog.next_state + prog.ref_next),
        "command": prog.command,
        "np": len(prog.cov_state),
        "cov_init": [(cov(k), lit(v)) for k, (_, v) in enumerate(model.initial_covariance)],
        "initial_weights": [(i, lit(w)) for i, w in enumerate(model.initial_weights) if i > 0 and w != 0.0],
        "m": m,
        "lv": lv,
        "life": _life_context(model.lifecycle, var, lit),
    }


_OPS = {"force_at_least": ">=", "force_below": "<"}
_TEXT = {"force_at_least": "contact: y >= lifecycle.contact_force for lifecycle.contact_samples samples",
         "force_below": "loss: y < lifecycle.loss_force for lifecycle.loss_samples samples",
         "always": "lost for one sample, then the approach again"}


def _life_context(life, var, lit) -> dict | None:
    """The life cycle's program and transitions as the templates print them (None without one)."""
    if life is None:
        return None
    zero = lit(0.0)
    engaged = [(var(dst), zero if src == "zero" else src) for dst, src in life.engaged]
    return {"drive": statements(life.drive, var, lit), "velocity": statements(life.velocity, var, lit),
            "engage": statements(life.engage, var, lit), "engaged": engaged,
            "contact_force": lit(life.contact_force),
            "transitions": [{"source": t.source, "target": t.target, "test": t.test, "op": _OPS.get(t.test),
                             "level": lit(t.level), "samples": t.samples, "engage": t.engage, "text": _TEXT[t.test]}
                            for t in life.transitions],
            "modes": [(md.name, md.bit, md.text) for md in life.modes]}


def render(target, model, spec_file: str) -> dict[str, str]:
    """Render ``target``'s files for ``model``: {file name: text}. Pure: nothing is written."""
    env = environment(getattr(target, "template_folder", None))
    ctx = target.context(model)
    out = {}
    for fname, tmpl in target.files(model.name):
        body = env.get_template(tmpl).render(**ctx)
        head = banner(env, model, tmpl, spec_file)
        out[fname] = seal((_hash_comments(head) if fname == "CMakeLists.txt" else head) + body)
    return out


_UNSEALED = "0" * 64


def banner(env, model, template: str, spec_file: str) -> str:
    """The banner, its content hash a placeholder until :func:`seal` fills it in."""
    return env.get_template("banner.j2").render(template=template, content_sha256=_UNSEALED, spec_file=spec_file,
                                                **model.banner)


def _digest(text: str) -> str:
    """SHA-256 of a generated file with its own content-hash line blanked: banner and body."""
    return hashlib.sha256(_CONTENT_ANY.sub(lambda m: m.group(0).replace(m.group(1), _UNSEALED), text, count=1)
                          .encode()).hexdigest()


def seal(text: str) -> str:
    """Fill in the content hash: it covers the whole file, the banner included."""
    return text.replace(_UNSEALED, _digest(text), 1)


def _hash_comments(c_banner: str) -> str:
    """The C banner as '#' comments (CMake)."""
    lines = c_banner.splitlines()[1:-1]  # drop "/*" and " */"
    return "".join("#" + line[2:].rstrip() + "\n" if line.startswith(" *") else "#\n" for line in lines)


_ENDS = (BANNER_END, "# end of banner\n")
_CONTENT_ANY = re.compile(r"^(?: \*|#) content sha256: ([0-9a-f]{64})$", re.M)


def edited(text: str) -> bool | None:
    """True if a generated file (banner or body) no longer matches its content hash; None if it
    has no banner."""
    end = next((e for e in _ENDS if e in text), None)
    if end is None:
        return None
    m = _CONTENT_ANY.search(text.split(end, 1)[0])
    if m is None:
        return None
    return _digest(text) != m.group(1)


_BANNER_FIELDS = re.compile(r"^(?: \*|#) (spec|precision): +(.*)$", re.M)
_TEMPLATE = re.compile(r"from template (\S+)\.\n")


def read_banner(text: str) -> dict:
    """What a generated file's banner says: template, spec file, spec sha256, precision."""
    out = {}
    m = _TEMPLATE.search(text)
    if m:
        out["template"] = m.group(1)
    for key, value in _BANNER_FIELDS.findall(text.split(_ENDS[0], 1)[0].split(_ENDS[1], 1)[0]):
        if key == "spec":
            sm = re.match(r"(\S+) \(sha256 ([0-9a-f]{64})\)", value)
            if sm:
                out["spec_file"], out["spec_sha256"] = sm.group(1), sm.group(2)
        else:
            out[key] = value.strip()
    return out
