"""The robustness engine in C: the controller model printed lane-wise (the same program and
safety rules as the generated controller, from the same templates) over a chunk of
closed loops, with the tissue force printed by CasADi from the law's one definition,
compiled for the host and driven through ctypes. A chunk runs in blocks of BLOCK lanes (each
block through every sample, its arrays lane-minor so that every per-lane loop vectorizes and
its state stays in cache). Each lane's controller runs the same
program as the numpy batch (:func:`hcsynth.sim.batch.run_lanes`); its tissue's powers are
exp(y log x) from the vector math library, so the metrics agree to about 1e-14 N, not to the last bit (tests
hold them to 1e-9 N and the flags and fault bits equal)."""

from __future__ import annotations

import ctypes
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from ..backends.toolchain import ToolchainError, c_compiler, host_library, host_library_available
from ..backends.c import common_context
from ..backends.cfamily import Storage, environment, step_context
from ..lower.lifecycle import MODES
from ..lower.model import FAULT, lower
from ..physics.axis import strain_input, surface_input, transitions
from ..physics.equilibrium import equilibria
from ..physics.laws import LAWS, Contact, strain_law, tissue_force_law
from ..physics.surface import start_offsets
from ..analysis.safety import DIVERGED_FORCE_N
from ..sim.batch import BatchResult
from ..sim.metrics import HOLD_AFTER_S

FLAGS = ["-std=c99", "-O3", "-march=native", "-mprefer-vector-width=512"]
# The tissue's own unit: the law inlined into the lane loop and vectorized (the widest vectors
# the host has: -mprefer-vector-width=512 lets AVX-512 machines use them), its powers from the
# vector math library's exp and log (-ffast-math, in this unit only: the controller keeps IEEE order).
# The kernel pads the lanes to a multiple of LANE_PAD in 64-byte aligned arrays, so every
# lane is computed in the vector body, never in a scalar remainder: a sample's numbers do not
# depend on where it falls in a chunk (tests: chunking does not change the result).
TISSUE_FLAGS = ["-fno-semantic-interposition", "-ffast-math"]
LANE_PAD = 8  # lanes are padded to a multiple of this: whole AVX-512 vectors
BLOCK = 64  # lanes a block runs every sample at once (a multiple of LANE_PAD): its state stays in cache


def c_engine_available() -> bool:
    """Whether the engine can be built and loaded here (:func:`host_library_available`)."""
    return host_library_available()


def kernel_source(model, law_model: str, damping_exponent: str = "beta") -> str:
    """The kernel (templates/engine/kernel.c.j2) for ``model`` against tissues of ``law_model``."""
    law = LAWS[law_model]
    ns = 3 if law.lag else 2
    m = model.augmented
    npk = len(model.program.cov_state)
    offk = m + 1 + npk

    def at(base: int):  # lane l of variable base + i: an int index folded, a loop variable's name added
        return lambda i: f"mem[{base + i} * n + l]" if isinstance(i, int) else f"mem[({i}{f' + {base}' if base else ''}) * n + l]"

    nvars = offk + m + len(model.program.ref_state)
    # the life cycle (hcsynth.lower.lifecycle): its velocity estimate the last real of a lane, its mode,
    # counter and modes entered in life[] (lane-minor); the engage a function of the lane
    life = {"vh": f"mem[{nvars} * n + l]", "mode": "life[l]", "count": "life[n + l]", "entered": "life[2 * n + l]"}
    lv = Storage(real=f"{model.name}_real", finite=f"{model.name}_finite", faults="faults[l]", u=f"mem[{m} * n + l]",
                 xa=at(0), P=at(m + 1), K=at(offk), rf=at(offk + m), gain_frozen="frozen[l]", nxa=str(m),
                 bit={f.name: f"FAULT_{f.name}" for f in model.faults}, finish=None, life=life.__getitem__,
                 mode={md.name: f"MODE_{md.name}" for md in MODES},
                 engage=lambda un: f"engage_state(n, l, mem, y, {un});")
    ctx = common_context(model) | step_context(model, lv)
    ctx |= {"ns": ns, "lanes_vars": nvars + (model.lifecycle is not None), "nparams": len(law.parameters),
            "lane_pad": LANE_PAD,
            "block": BLOCK, "hold_after": repr(float(HOLD_AFTER_S)),
            "strain": law.strain is not None, "col": COL, "nout": len(OUT_COLUMNS)}
    return environment().get_template("engine/kernel.c.j2").render(**ctx)


def _tissue_function(law_model: str, damping_exponent: str) -> ca.Function:
    return tissue_force_law(law_model, damping_exponent, name="tissue_force_one")


# Appended to CasADi's printed law: the loop over the lanes, in the tissue's own translation
# unit. The arguments point at locals, so the inlined law's null checks fold away.
_LANE_LOOP = """
static inline void lane_params(const double *restrict P, long ldp, long l, casadi_real *restrict p)
{
    int j;
    for (j = 0; j < %(np)d; ++j) {
        p[j] = P[j * ldp + l];
    }
}

void tissue_lanes(long n, const double *restrict x, const double *restrict xd, const double *restrict fs,
                  const double *restrict P, long ldp, double *restrict F)
{
    long l;

    for (l = 0; l < n; ++l) {
        casadi_real xi = x[l], xdi = xd[l], fi = fs[l], out = 0.0;
        casadi_real p[%(np)d];
        const casadi_real *a[4];
        casadi_real *r[1];
        lane_params(P, ldp, l, p);
        a[0] = &xi;
        a[1] = &xdi;
        a[2] = &fi;
        a[3] = p;
        r[0] = &out;
        casadi_f0(a, r, 0, 0, 0);
        F[l] = out;
    }
}
"""


# A strain law's strain g(x) of one lane (physics.axis.StrainInput adds a0 g(x(k)) + a1 g(x(k+1))).
_STRAIN_ONE = """
double tissue_strain_one(double x, const double *restrict P, long ldp, long l)
{
    casadi_real xi = x, out = 0.0;
    casadi_real p[%(np)d];
    const casadi_real *a[2];
    casadi_real *r[1];
    lane_params(P, ldp, l, p);
    a[0] = &xi;
    a[1] = p;
    r[0] = &out;
    (void)tissue_strain_p(a, r, 0, 0, 0);
    return out;
}
"""


def tissue_source(law_model: str, damping_exponent: str) -> str:
    f = _tissue_function(law_model, damping_exponent)
    strain = LAWS[law_model].strain is not None
    with tempfile.TemporaryDirectory(prefix="hcsynth-tissue-") as tmp:
        cg = ca.CodeGenerator("tissue.c", {"casadi_real": "double", "casadi_int": "long long int"})
        cg.add(f)
        if strain:
            cg.add(strain_law(law_model))
        cg.generate(tmp + "/")
        text = Path(tmp, "tissue.c").read_text()
    npar = {"np": len(LAWS[law_model].parameters)}
    # x^y as exp(y log x), which vectorizes to two cheap vector calls where the vector pow is one
    # dear one (the unit is -ffast-math: its last bits are not IEEE's anyway); the law guards
    # x > 0 itself, selecting 0 where the power of fmax(x, 0) = 0 was taken
    text = text.replace("#include <math.h>", "#include <math.h>\n#define pow(x, y) exp((y) * log(x))", 1)
    return text + _LANE_LOOP % npar + (_STRAIN_ONE % npar if strain else "")


def _library(kernel: str, tissue: str) -> str:
    """The engine compiled into a shared library (once per machine and source); its path."""
    return host_library("engine", (("kernel.c", kernel, tuple(FLAGS)), ("tissue.c", tissue, (*FLAGS, *TISSUE_FLAGS))),
                        ("-lm",))


_ENGINES: dict = {}


def _engine(model, law_model: str, damping_exponent: str):
    """The compiled kernel of (controller, law), built and loaded once per process."""
    key = (model.spec_sha256, model.name, model.numeric.name, law_model, damping_exponent)
    if key not in _ENGINES:
        path = _library(kernel_source(model, law_model, damping_exponent), tissue_source(law_model, damping_exponent))
        try:
            lib = ctypes.CDLL(path)
        except OSError as e:  # built for another machine (a cross compiler, -m32)
            raise ToolchainError(f"<system>: CC: the robustness engine built with {' '.join(c_compiler())!r} cannot "
                                 f"be loaded here ({e}); allowed: a host compiler, or --engine numpy") from None
        fn = getattr(lib, f"{model.name}_engine")
        fn.restype = ctypes.c_int
        fn.argtypes = [t for _, t in ENGINE_SIGNATURE]  # ctypes checks every argument against the C prototype
        _ENGINES[key] = (lib, fn)
    return _ENGINES[key][1]


_D, _L = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_long)
ENGINE_SIGNATURE = (  # <prefix>_engine's parameters in order (templates/engine/kernel.c.j2), one table
    ("n", ctypes.c_long), ("steps", ctypes.c_long), ("ts", ctypes.c_double), ("step_time", ctypes.c_double),
    ("r_initial", ctypes.c_double), ("force_max", ctypes.c_double), ("has_force_max", ctypes.c_int),
    ("diverged_n", ctypes.c_double), ("params", _D), ("E", _D), ("e", _D), ("s0", _D), ("gain", _D),
    ("delay", _L), ("rows", ctypes.c_long), ("bias", _D), ("noise", _D), ("noise_std", _D), ("final", _D),
    ("out", _D), ("sa0", _D), ("sa1", _D), ("surf", _D), ("surf_lanes", ctypes.c_int))
#: the engine's output per lane: out[column * lanes + lane] (lanes padded), written by the kernel at these
#: indices (templates/engine/kernel.c.j2 reads them as col.<name>) and decoded here by name
OUT_COLUMNS = ("rise_time_s", "overshoot_n", "mfe_n", "variance_n2", "peak_n", "final_error_n", "diverged",
               "contact_loss", "force_limit", "faults", "hold_sq_sum_n2", "hold_max_error_n")
COL = {name: i for i, name in enumerate(OUT_COLUMNS)}
NOISE_BYTES_MAX = 64 * 2**20  # the sensor noise the engine holds at once: more lanes run in turns


def run_lanes_c(d, lanes, steps: int, precision: str | None = None) -> BatchResult:
    """:func:`hcsynth.sim.batch.run_lanes` on the compiled engine (the spec's reference,
    duration and limits). With sensor noise, or a surface of each lane's own (drawn scales of its
    sinusoids), the engine reads every step's values of its lanes from memory: lanes run in groups
    whose values fit NOISE_BYTES_MAX (the same numbers: lanes are independent)."""
    n = lanes.size
    per_lane = 8 * (lanes.noise is not None) + 16 * lanes.own_surface(d.spec.simulation.surface)  # bytes a lane a step held
    group = max(LANE_PAD, NOISE_BYTES_MAX // max(1, per_lane * steps) // LANE_PAD * LANE_PAD)
    if per_lane and n > group:
        parts = [_run_lanes_c(d, lanes.take(np.arange(a, min(a + group, n))), steps, precision)
                 for a in range(0, n, group)]
        return BatchResult(metrics={k: np.concatenate([p.metrics[k] for p in parts]) for k in parts[0].metrics},
                           faults=np.concatenate([p.faults for p in parts]), kept={},
                           flags={k: np.concatenate([p.flags[k] for p in parts]) for k in parts[0].flags})
    return _run_lanes_c(d, lanes, steps, precision)


def _run_lanes_c(d, lanes, steps: int, precision: str | None = None) -> BatchResult:
    model = lower(d, precision)
    law = LAWS[lanes.model]
    ns = 3 if law.lag else 2
    fn = _engine(model, lanes.model, lanes.damping_exponent)
    n = lanes.size
    sim = d.spec.simulation
    ref = sim.reference
    ones = np.ones(n)
    p = {k: np.broadcast_to(np.asarray(lanes.params[k], dtype=float), (n,)) for k in law.parameters}
    kv = ones * d.spec.velocity_damping if lanes.velocity_damping is None else np.asarray(lanes.velocity_damping)
    if law.lag or np.any(kv != kv[0]):
        E, e = transitions(lanes.model, p, kv, d.sample_time)
    else:  # one axis for every lane
        E1, e1 = transitions(lanes.model, {k: v[:1] for k, v in p.items()}, kv[:1], d.sample_time)
        E, e = np.broadcast_to(E1, (n,) + E1.shape[1:]), np.broadcast_to(e1, (n,) + e1.shape[1:])
    si = strain_input(Contact(lanes.model, p), d.sample_time)
    surf = None
    # hcsynth.sim.batch's surface, at the end of the last sample too (a lag law's force state reads k + 1)
    xs, vs = lanes.surface(sim.surface, steps + 1, d.sample_time)
    dx, dv = start_offsets(sim, xs[0], vs[0])
    x0 = equilibria(lanes.model, p, ref.initial, lanes.damping_exponent) if sim.start == "contact" else np.zeros(n)
    s0 = np.zeros((n, ns))
    s0[:, 0] = x0 + dx
    s0[:, 1] = dv
    if sim.surface.moving and xs.ndim == 1:  # position and velocity at every sample, interleaved
        surf = np.ascontiguousarray(np.stack([xs, vs], axis=1), dtype=float)
    if law.lag:
        s0[:, 2] = ref.initial
    delay = np.zeros(n, dtype=np.int64) if lanes.delay is None else np.asarray(lanes.delay, dtype=np.int64)
    rows = int(delay.max()) + 1
    # every array lane-minor over nb lanes, the padding lanes copies of lane 0 (computed, never read)
    nb = -(-n // LANE_PAD) * LANE_PAD

    def soa(a, dtype=float):  # (n, ...) -> (..., nb), contiguous and 64-byte aligned (whole vectors from lane 0)
        a = np.asarray(a, dtype=dtype).reshape(n, -1).T
        raw = np.empty(a.shape[0] * nb * 8 + 64, dtype=np.uint8)
        at = -raw.ctypes.data % 64
        out = raw[at:at + a.shape[0] * nb * 8].view(dtype).reshape(a.shape[0], nb)
        out[:, :n] = a
        out[:, n:] = a[:, :1]
        return out

    noise = None
    if lanes.noise is not None:
        noise = soa(np.stack([lanes.noise(k) for k in range(steps)], axis=1))  # (steps, nb)
    args = [soa(a) for a in (np.stack([p[k] for k in law.parameters], axis=1), E.reshape(n, ns * ns), e, s0,
                             ones if lanes.gain is None else lanes.gain, ones * 0.0 if lanes.bias is None else lanes.bias,
                             ones * 0.0 if lanes.noise_std is None else lanes.noise_std, lanes.final)]
    if si is None and sim.surface.moving and law.lag:  # Kelvin-Boltzmann: the surface's share of its force state
        si = surface_input(Contact(lanes.model, p), d.sample_time)
    sa = [None, None] if si is None else [soa(np.broadcast_to(c, (n,))) for c in (si.a0, si.a1)]
    delay_c = soa(delay, np.int64).ravel()
    if xs.ndim == 2:  # each lane its own surface: position rows then velocity rows, (2 steps, nb)
        surf = soa(np.concatenate([xs, vs], axis=0).T).reshape(2 * (steps + 1), nb)
    out = np.zeros((len(OUT_COLUMNS), nb))
    fm = d.spec.limits.force_max
    dbl = ctypes.POINTER(ctypes.c_double)
    ptr = lambda a: a.ctypes.data_as(dbl)  # noqa: E731
    rc = fn(ctypes.c_long(nb), ctypes.c_long(steps), ctypes.c_double(d.sample_time), ctypes.c_double(ref.step_time),
            ctypes.c_double(ref.initial), ctypes.c_double(0.0 if fm is None else fm), ctypes.c_int(fm is not None),
            ctypes.c_double(DIVERGED_FORCE_N), ptr(args[0]), ptr(args[1]), ptr(args[2]), ptr(args[3]), ptr(args[4]),
            delay_c.ctypes.data_as(ctypes.POINTER(ctypes.c_long)), ctypes.c_long(rows), ptr(args[5]),
            None if noise is None else ptr(noise), ptr(args[6]), ptr(args[7]), ptr(out),
            None if sa[0] is None else ptr(sa[0]), None if sa[1] is None else ptr(sa[1]),
            None if surf is None else ptr(surf), ctypes.c_int(int(xs.ndim == 2)))
    if rc != 0:
        raise MemoryError("the robustness engine could not allocate its work arrays")
    out = out[:, :n]
    col = {name: out[i] for name, i in COL.items()}
    held = int(np.count_nonzero(np.arange(steps) * d.sample_time >= ref.step_time + HOLD_AFTER_S))
    with np.errstate(invalid="ignore", divide="ignore"):
        hold = {"hold_rms_error_n": np.sqrt(col["hold_sq_sum_n2"] / held) if held else np.full(n, np.nan),
                "hold_max_error_n": col["hold_max_error_n"] if held else np.full(n, np.nan)}
    metrics = {"rise_time_s": np.where(col["rise_time_s"] >= 0, col["rise_time_s"], np.nan),
               "overshoot_n": col["overshoot_n"], "mfe_n": col["mfe_n"], "std_n": np.sqrt(col["variance_n2"]),
               "peak_n": col["peak_n"], "final_error_n": col["final_error_n"], **hold}
    faults = col["faults"].astype(np.int64)
    flags = {"diverged": col["diverged"] > 0, "contact_loss": col["contact_loss"] > 0,
             "force_limit": col["force_limit"] > 0, "saturated": (faults & FAULT["SATURATED"]) != 0}
    return BatchResult(metrics=metrics, faults=faults, kept={}, flags=flags)
